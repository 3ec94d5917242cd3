"""Estimating a vehicle's parameters from experiments (thesis Appendix B, section 4.2).

section: 2-D added mass of cross-sections; components: mass properties and strip theory;
tow: translational drag from the falling-weight experiment; decay: rotational drag from
free-decay gyro records; project: all of it into a vehicle file; synthetic: example data from
a known vehicle. Guide: docs/identification.md.
"""
