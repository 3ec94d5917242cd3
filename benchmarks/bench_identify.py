"""Time of each identification step on the shipped synthetic examples.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_identify.py`` (from the repository
root). One run each; the first includes building the 2-D section tables (once per process).
"""

from __future__ import annotations

import argparse
import time

from geoauv.identify import section
from geoauv.identify.components import load_components
from geoauv.identify.decay import fit_decay, load_decay
from geoauv.identify.estimate import estimate
from geoauv.identify.project import identify_project

EXAMPLES = "examples/identify"


def _timed(label: str, action) -> None:
    start = time.perf_counter()
    action()
    print(f"  {label:<66} {time.perf_counter() - start:6.2f} s")


def main() -> None:
    print("identification steps on examples/identify (synthetic):")
    _timed("section tables (62 panel solutions, once per process)", section._tables)
    parts, fluid = load_components(f"{EXAMPLES}/lauv-components.toml")
    _timed("components: mass properties + strip theory + 200 Monte Carlo draws",
           lambda: estimate(parts, fluid))
    _timed("components: panel method (Capytaine, two meshes) + 200 draws",
           lambda: estimate(parts, fluid, method="panel"))
    _timed("decay fit: 3 records, 7 parameters (full-dynamics simulations)",
           lambda: fit_decay(load_decay(f"{EXAMPLES}/lauv-decay.toml")))
    _timed("identify vehicle: the whole project", lambda: identify_project(
        f"{EXAMPLES}/lauv-project.toml"))


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    main()
