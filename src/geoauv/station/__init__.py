"""The Lego AUV's ground station (thesis Appendix A): protocol, links, virtual vehicle,
maneuver map, estimator, web page, recording, flying a plan. Guide: docs/station.md."""
