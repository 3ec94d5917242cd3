"""Obstacles: axis-aligned boxes and half-spaces in the inertial frame (m, z down).

An obstacle file (TOML), or a mission file, holds ``[[obstacle]]`` tables::

    clearance_m = 0.05                  # kept around the vehicle's bounding box
    [[obstacle]]
    name = "ridge"
    kind = "box"
    min_m = [0.2, -1.0, 1.15]
    max_m = [0.6, 1.0, 2.0]
    [[obstacle]]
    name = "ceiling"
    kind = "half-space"
    normal = [0, 0, 1]                  # free side: normal . r >= offset_m
    offset_m = 0.6

The surface is the half-space z >= 0 (:data:`SURFACE`), added unless the file sets
``surface = false``. The vehicle is its bounding box (``dimensions_m`` of the vehicle file,
centred on the body origin C_G) grown by the clearance. Against a half-space the test is exact
(the lowest corner); against a box it is conservative: the box of the vehicle's corners,
aligned with the axes, must not overlap the obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv import se3
from geoauv.errors import GeoauvError, InputError, MissionFileError
from geoauv.motion import Plan
from geoauv.tomlread import Reader, read_toml

Array = NDArray[np.float64]
CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) / 2
SAMPLES_PER_MOTION = 101


@dataclass(frozen=True)
class Obstacle:
    """A box (``low``, ``high`` corners) or a half-space (free side ``normal . r >= offset``)."""

    name: str
    kind: str
    low: Array | None = None
    high: Array | None = None
    normal: Array | None = None
    offset: float = 0.0

    def intrudes(self, corners: Array, clearance: float) -> Array:
        """Per pose (corners: poses x 8 x 3, m), is the vehicle within ``clearance`` of it?"""
        if self.kind == "half-space":
            return (corners @ self.normal).min(axis=1) < self.offset + clearance
        lo, hi = corners.min(axis=1) - clearance, corners.max(axis=1) + clearance
        return np.all((lo < self.high) & (hi > self.low), axis=1)

    def describe(self) -> str:
        if self.kind == "half-space":
            return (f"'{self.name}' (half-space {_vec(self.normal)} . r >= {self.offset:g} m)")
        return f"'{self.name}' (box from {_vec(self.low)} to {_vec(self.high)} m)"


SURFACE = Obstacle("surface", "half-space", normal=np.array([0.0, 0.0, 1.0]), offset=0.0)


@dataclass(frozen=True)
class Obstacles:
    """The obstacles of a plan and the clearance (m) kept from them."""

    items: tuple[Obstacle, ...] = (SURFACE,)
    clearance: float = 0.0

    def __add__(self, other: Obstacles) -> Obstacles:
        names = {o.name for o in self.items}
        return Obstacles(self.items + tuple(o for o in other.items if o.name not in names),
                         max(self.clearance, other.clearance))


SURFACE_ONLY = Obstacles()


@dataclass(frozen=True)
class Collision:
    """The first pose of a plan too close to an obstacle."""

    segment: int  # 1-based
    segment_name: str
    time: float  # mission time, s
    obstacle: Obstacle

    def __str__(self) -> str:
        return (f"segment {self.segment} '{self.segment_name}' comes within the clearance of "
                f"obstacle {self.obstacle.describe()} at t = {self.time:.2f} s")


def body_corners(poses: Array, dimensions: tuple[float, float, float]) -> Array:
    """World corners (poses x 8 x 3) of the bounding box for 4x4 poses (N x 4 x 4)."""
    local = CORNERS * np.asarray(dimensions, dtype=float)
    return poses[:, None, :3, 3] + np.einsum("nij,kj->nki", poses[:, :3, :3], local)


def pose_collision(pose: Array, dimensions: tuple[float, float, float],
                   obstacles: Obstacles) -> Obstacle | None:
    """The first obstacle a single pose is too close to, or None."""
    corners = body_corners(pose[None], dimensions)
    return next((o for o in obstacles.items if o.intrudes(corners, obstacles.clearance)[0]),
                None)


def first_collision(plan: Plan, dimensions: tuple[float, float, float], obstacles: Obstacles,
                    samples: int = SAMPLES_PER_MOTION) -> Collision | None:
    """The earliest sampled pose of the plan too close to an obstacle (None: clear)."""
    for k, (motion, t0) in enumerate(zip(plan.motions, plan.start_times, strict=True)):
        t = np.linspace(0.0, motion.duration, samples)
        poses = motion.start @ se3.exp_along(motion.twist, motion.progress(t)[0])
        corners = body_corners(poses, dimensions)
        hits = [(int(np.argmax(mask)), o) for o in obstacles.items
                if (mask := o.intrudes(corners, obstacles.clearance)).any()]
        if hits:
            j, obstacle = min(hits, key=lambda h: h[0])
            return Collision(k + 1, motion.name, float(t0 + t[j]), obstacle)
    return None


def parse_obstacles(top: Reader, settings: Reader | None = None,
                    error: type[GeoauvError] = MissionFileError) -> Obstacles:
    """The ``[[obstacle]]`` tables of ``top``; ``clearance_m`` and ``surface`` (default true)
    from ``settings`` (the [mission] table of a mission file; ``top`` in an obstacle file)."""
    settings = settings or top
    entries = top.get("obstacle", [])
    if not isinstance(entries, list):
        raise top.fail("obstacle", entries, "[[obstacle]] tables")
    items = [SURFACE] if settings.flag("surface", True) else []
    for k, entry in enumerate(entries, start=1):
        if not isinstance(entry, dict):
            raise top.fail(f"obstacle[{k}]", entry, "a table")
        items.append(_obstacle(Reader(entry, top.file, f"obstacle[{k}].", error), k))
    names = [o.name for o in items]
    if len(set(names)) != len(names):
        raise top.fail("obstacle", names, "distinct obstacle names")
    clearance = (settings.number("clearance_m", "m", nonneg=True)
                 if settings.has("clearance_m") else 0.0)
    return Obstacles(tuple(items), clearance)


def _obstacle(r: Reader, k: int) -> Obstacle:
    kind = r.text("kind")
    name = r.text("name", f"obstacle {k}")
    if kind == "box":
        low, high = np.array(r.vector("min_m", 3, "m")), np.array(r.vector("max_m", 3, "m"))
        if np.any(high <= low):
            raise r.fail("max_m", high.tolist(), f"each coordinate above min_m {low.tolist()}")
        r.finish()
        return Obstacle(name, "box", low=low, high=high)
    if kind == "half-space":
        normal = np.array(r.vector("normal", 3, "a direction"))
        size = float(np.linalg.norm(normal))
        if not size > 0:
            raise r.fail("normal", normal.tolist(), "a non-zero direction")
        offset = r.number("offset_m", "m")
        r.finish()
        return Obstacle(name, "half-space", normal=normal / size, offset=offset / size)
    raise r.fail("kind", kind, "'box' or 'half-space'")


def load_obstacles(path: str) -> Obstacles:
    """An obstacle file (``--obstacles FILE``)."""
    if not Path(path).is_file():
        raise InputError("no such file (expected a TOML obstacle file)",
                         field="obstacles", value=path)
    top = Reader(read_toml(Path(path), MissionFileError), path, error=MissionFileError)
    if not top.data:
        raise InputError("an empty file: expected [[obstacle]] tables "
                         "(or the surface and clearance_m settings)", field="obstacles", value=path)
    out = parse_obstacles(top)
    top.finish()
    return out


def _vec(v: Array) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"

