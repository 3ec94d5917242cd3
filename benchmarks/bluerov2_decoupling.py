"""What decouples on the BlueROV2 Heavy with all eight thrusters and with one or two lost.

For every set of failed thrusters (none, each one, each pair) prints the rank of the input
distribution G^-1 T, the families of decoupling fields (:func:`geoauv.decoupling.families`)
and which pure motions (surge .. yaw, both directions) decouple
(:func:`geoauv.decoupling.check_field`), with the linear damping and without it (L = 0), so
that its part is seen. docs/bluerov2.md quotes the table.

    python benchmarks/bluerov2_decoupling.py
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace

import numpy as np

from geoauv.allocation import AXES
from geoauv.decoupling import check_field, families, thruster_inputs
from geoauv.vehicle import Vehicle


def pure_motions(vehicle: Vehicle, failed: tuple[int, ...]) -> str:
    """The pure motions that decouple, both ways ('surge sway ...')."""
    inputs = thruster_inputs(vehicle, failed)
    names = [AXES[k] for k in range(6)
             if (c := check_field(inputs, np.eye(6)[k])).decoupling and c.reverse_decoupling]
    return " ".join(names) or "none"


def main() -> None:
    vehicle = Vehicle.load("bluerov2-heavy")
    undamped = replace(vehicle, linear_drag=np.zeros(6))
    cases = [()] + [(k,) for k in range(1, 9)] + list(itertools.combinations(range(1, 9), 2))
    print("| failed | rank | families (dimension) | pure motions that decouple | "
          "same with L = 0 |")
    print("|---|---|---|---|---|")
    for failed in cases:
        inputs = thruster_inputs(vehicle, failed)
        found = ", ".join(f"{f.kind} ({f.dimension})" for f in families(inputs))
        print(f"| {','.join(map(str, failed)) or 'none'} | {inputs.rank} | {found} | "
              f"{pure_motions(vehicle, failed)} | {pure_motions(undamped, failed)} |")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    main()
