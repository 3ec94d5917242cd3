"""Proportional control: stick and trigger deflections -> body wrench -> thruster forces ->
NXT powers, through the project's geometric allocation (thesis section 4.2).

The page reads the pad through a profile (``PadProfile``: for each of the five axes the LAUV
can push, surge, heave, roll, pitch and yaw, a pad axis or trigger pair, a sign and a dead
zone) and sends each axis as a fraction −1..1. ``WrenchMap`` scales the fractions by the
largest pure force or moment the thrusters give along that body axis
(``allocation.axis_envelope``), so that 1 is full authority along one axis alone; the body
wrench σ (N, N m; body axes x fore, y starboard, z keel, thesis eq. 2.2's basis) is allocated
with ``Allocator.bounded`` (u = T⁺σ moved along the null space into the thrust limits); when
a combination of axes asks more than the thrusters can give, σ is scaled down as a whole
(its direction kept) until it fits. Each thrust is turned into an NXT power by the inverse of
its thruster's curve (``allocation.thrust_to_power``).

Signs: a positive fraction pushes along the positive body axis: surge forward, heave down
(z keel), roll starboard side down, pitch bow up, yaw bow to starboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geoauv.allocation import AXES, Allocator, axis_envelope, thrust_to_power
from geoauv.errors import InputError
from geoauv.readers import read_toml
from geoauv.vehicle import Vehicle

WRENCH_AXES = ("surge", "heave", "roll", "pitch", "yaw")
SOURCES = ("axis", "triggers")  # a stick axis (index), or right trigger minus left trigger
TRIGGERS = (6, 7)  # W3C standard buttons L2, R2 (analog values 0..1)


@dataclass(frozen=True)
class AxisMap:
    """One wrench axis from the pad: ``source`` "axis" (pad axis ``index``) or "triggers"
    (R2 − L2); ``sign`` ±1; ``dead_zone`` 0..0.9 of the deflection, rescaled beyond it."""

    source: str
    index: int
    sign: int
    dead_zone: float


# W3C standard pad: axes 0/1 left stick x/y, 2/3 right stick x/y; x +1 right, y +1 pulled back
DEFAULT_PROFILE = {
    "surge": AxisMap("triggers", 0, 1, 0.05),  # R2 forward, L2 astern
    "heave": AxisMap("axis", 1, -1, 0.15),  # left stick pushed forward: dive
    "roll": AxisMap("axis", 0, 1, 0.15),  # left stick right: starboard side down
    "pitch": AxisMap("axis", 3, 1, 0.15),  # right stick pulled back: bow up
    "yaw": AxisMap("axis", 2, 1, 0.15),  # right stick right: bow to starboard
}


def dead_zone(value: float, zone: float) -> float:
    """A deflection −1..1 with the dead zone removed and the rest rescaled to −1..1."""
    if abs(value) <= zone:
        return 0.0
    return math.copysign((abs(value) - zone) / (1.0 - zone), value)


def profile_from_dict(data: dict, where: str) -> dict[str, AxisMap]:
    """A checked profile {axis: AxisMap} from a parsed TOML table or a page message."""
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a table of axes {', '.join(WRENCH_AXES)}")
    out = {}
    for axis in WRENCH_AXES:
        item = data.get(axis, {})
        if not isinstance(item, dict):
            raise InputError(f"{where}: {axis} = {item!r}: expected a table")
        default = DEFAULT_PROFILE[axis]
        source = item.get("source", default.source)
        index = item.get("index", default.index)
        sign = item.get("sign", default.sign)
        zone = item.get("dead_zone", default.dead_zone)
        if source not in SOURCES:
            raise InputError(f"{where}: {axis}.source = {source!r}: expected axis or triggers")
        if not (isinstance(index, int) and not isinstance(index, bool) and 0 <= index < 8):
            raise InputError(f"{where}: {axis}.index = {index!r}: expected a pad axis 0..7")
        if sign not in (1, -1) or isinstance(sign, bool):
            raise InputError(f"{where}: {axis}.sign = {sign!r}: expected 1 or -1")
        if not (isinstance(zone, int | float) and not isinstance(zone, bool)
                and 0.0 <= zone <= 0.9):
            raise InputError(f"{where}: {axis}.dead_zone = {zone!r}: expected 0..0.9")
        out[axis] = AxisMap(source, index, sign, float(zone))
    unknown = set(data) - set(WRENCH_AXES)
    if unknown:
        raise InputError(f"{where}: unknown axis {sorted(unknown)[0]!r}: expected "
                         f"{', '.join(WRENCH_AXES)}")
    return out


def load_profile(path: str | Path | None) -> dict[str, AxisMap]:
    """The pad profile of a TOML file (``[surge]`` source/index/sign/dead_zone ...), or the
    default when ``path`` is None or does not exist yet."""
    if path is None or not Path(path).exists():
        return dict(DEFAULT_PROFILE)
    data = read_toml(path, InputError, "pad profile")
    return profile_from_dict(data, str(path))


def profile_toml(profile: dict[str, AxisMap]) -> str:
    """The profile as TOML text (the page's mapping screen saves it; tomlwrite.dumps)."""
    from geoauv.tomlwrite import dumps

    header = ("geoauv station pad profile: wrench axis <- pad axis (W3C standard layout)\n"
              "source: axis (stick axis index) or triggers (R2 - L2); sign +1/-1; dead_zone\n"
              "0..0.9. Positive: surge forward, heave down, roll starboard down, pitch bow up,\n"
              "yaw bow to starboard.")
    return dumps({axis: vars(profile[axis]) for axis in WRENCH_AXES}, header)


def profile_json(profile: dict[str, AxisMap]) -> dict:
    return {axis: vars(m) for axis, m in profile.items()}


class WrenchMap:
    """Fractions of full authority per wrench axis -> NXT powers per thruster."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.allocator = Allocator(vehicle)
        envelope = axis_envelope(vehicle)
        rows = [AXES.index(a) for a in WRENCH_AXES]
        self.rows = rows
        self.scale = envelope[rows]  # (5, 2): (min, max) per axis, N or N m

    def wrench(self, fractions: dict[str, float]) -> np.ndarray:
        """σ (6, N and N m) for fractions −1..1 per axis (missing axes 0)."""
        sigma = np.zeros(6)
        for k, axis in enumerate(WRENCH_AXES):
            f = float(np.clip(fractions.get(axis, 0.0), -1.0, 1.0))
            sigma[self.rows[k]] = f * (self.scale[k, 1] if f >= 0 else -self.scale[k, 0])
        return sigma

    def thrusts(self, sigma: np.ndarray) -> tuple[np.ndarray, float]:
        """(u, factor): thruster forces (N) for factor·σ, the largest factor ≤ 1 that the
        thrust limits allow (bisection, 20 halvings)."""
        u, ok = self.allocator.bounded(sigma)
        if ok:
            return u, 1.0
        low, high = 0.0, 1.0
        for _ in range(20):
            mid = 0.5 * (low + high)
            if self.allocator.bounded(mid * sigma)[1]:
                low = mid
            else:
                high = mid
        return self.allocator.bounded(low * sigma)[0], low

    def powers(self, fractions: dict[str, float]) -> tuple[int, ...]:
        """NXT powers (−100..100) per thruster, in the vehicle file's order."""
        u, _ = self.thrusts(self.wrench(fractions))
        u = np.where(np.abs(u) < 1e-9, 0.0, u)  # round-off of an unused thruster: off
        return tuple(int(np.clip(np.round(thrust_to_power(t.motor.curve_power,
                                                          t.motor.curve_thrust, f)), -100, 100))
                     for t, f in zip(self.vehicle.thrusters, u, strict=True))
