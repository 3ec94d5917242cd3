"""The T200 thrust curve of the BlueROV2 Heavy's vehicle file from Blue Robotics' bench data.

Reads ``T200-Public-Performance-Data-10-20V-September-2019.xlsx`` (an .xlsx is a zip of XML:
read with the standard library) at one supply voltage and prints the ``[motor.t200]``
``thrust_curve_power`` / ``thrust_curve_N`` lines of ``vehicles/bluerov2-heavy.toml``: the
command as a power -100..100 = (PWM - 1500 us) / 4, the force in N = kgf * 9.80665, every
``--step`` us of PWM. ``tests/test_bluerov2.py`` reads the same data to check the shipped file.

    python benchmarks/t200_curve.py /work/shared/peers/bluerov2/T200-...xlsx --volts 16
"""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET
import zipfile

KGF = 9.80665  # N per kgf
NS = {"m": "http://schemas.openxmlformats.org/spreadsheetml/2006/main",
      "r": "http://schemas.openxmlformats.org/officeDocument/2006/relationships"}


def t200_table(path: str, volts: int) -> list[tuple[int, float]]:
    """(PWM us, thrust N) rows of the sheet named '<volts> V'."""
    with zipfile.ZipFile(path) as z:
        book = ET.fromstring(z.read("xl/workbook.xml"))
        rels = {r.attrib["Id"]: r.attrib["Target"]
                for r in ET.fromstring(z.read("xl/_rels/workbook.xml.rels"))}
        sheet = next(s for s in book.find("m:sheets", NS) if s.attrib["name"] == f"{volts} V")
        target = rels[sheet.attrib[f"{{{NS['r']}}}id"]]
        rows = ET.fromstring(z.read(f"xl/{target}")).iter(f"{{{NS['m']}}}row")
        next(rows)  # the header
        out = []
        for row in rows:
            cells = {c.attrib["r"][0]: c.find("m:v", NS) for c in row}
            out.append((int(float(cells["A"].text)), float(cells["F"].text) * KGF))
        return out


def curve(path: str, volts: int, step: int) -> tuple[list[float], list[float]]:
    """(powers, thrusts N) every ``step`` us of PWM from 1100 to 1900."""
    rows = [(pwm, f) for pwm, f in t200_table(path, volts) if (pwm - 1100) % step == 0]
    return [(pwm - 1500) / 4.0 for pwm, _ in rows], [round(f, 4) for _, f in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("xlsx")
    parser.add_argument("--volts", type=int, default=16)
    parser.add_argument("--step", type=int, default=16, help="PWM step (us)")
    args = parser.parse_args()
    power, thrust = curve(args.xlsx, args.volts, args.step)
    print(f"thrust_curve_power = {[round(p, 1) for p in power]}")
    print(f"thrust_curve_N = {thrust}")


if __name__ == "__main__":
    main()
