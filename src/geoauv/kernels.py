"""numba's start-up in a process, as a stage of its own (issue 22: the times a command reports
are the work's own).

The first compiled kernel a fresh process calls pays numba's one-time start-up: the compiler
context installs its registries of implementations (0.44 s on the idle 2-core machine,
0.5-0.9 s beside other work), then each kernel's machine code is read from numba's on-disk
cache (0.01-0.35 s each). :func:`start` does both up front, for the kernels ``mission run``
calls (:func:`mission_kernels`), and says how long it took, imports of the modules that hold
them included; the command prints that as its start-up.
Nothing is compiled here that is not cached already: a kernel not in the cache (a fresh
install before ``make``'s warm-up, a changed source) compiles when it is first called, and
that time stays in the stage that calls it.
"""

from __future__ import annotations

import importlib
import time

# "module:kernel" of what planning and flying a mission call first (geoauv.core)
PLAN_KERNELS = ("geoauv.core.lie:exp", "geoauv.core.lie:euler_matrix",
                "geoauv.core.lie:matrix_euler", "geoauv.core.lie:matrix_quat",
                "geoauv.core.forcing:profile_eval", "geoauv.core.forcing:motion_force")
FLIGHT_KERNELS = ("geoauv.core.forcing:motion_samples", "geoauv.core.integrator:dop853",
                  "geoauv.core.lie:quat_matrices", "geoauv.core.allocation:thrust_power")
CLOSED_LOOP_KERNELS = ("geoauv.core.loop:fly", "geoauv.core.lie:tracking_error",
                       "geoauv.core.lie:quat_matrix", "geoauv.core.rigid_body:restoring")


def mission_kernels(rate_hz: float) -> tuple[str, ...]:
    """The kernels of planning a mission and flying it: the continuous proof (``rate_hz``
    0) or at a command rate (the closed loop; the integrator for the plan's own flight)."""
    return PLAN_KERNELS + FLIGHT_KERNELS + (CLOSED_LOOP_KERNELS if rate_hz > 0 else ())


def kernel(name: str):
    """The numba dispatcher ``module:kernel``."""
    module, attribute = name.split(":")
    return getattr(importlib.import_module(module), attribute)


def cached_signatures(dispatcher) -> list:
    """The signatures numba's on-disk cache holds for ``dispatcher`` (its index file; read
    through numba's cache object, a private part of numba 0.60-0.68: none if that moved)."""
    try:
        return [key[0] for key in dispatcher._cache._cache_file._load_index()]
    except AttributeError:
        return []


def start(names: tuple[str, ...]) -> float:
    """Start numba's compiler context and read the cached machine code of the kernels
    ``names`` (every signature cached for each), without running them; seconds taken."""
    began = time.perf_counter()
    from numba.core.registry import cpu_target

    cpu_target.target_context.refresh()
    cpu_target.typing_context.refresh()
    for name in names:
        dispatcher = kernel(name)
        for signature in cached_signatures(dispatcher):
            dispatcher.compile(signature)
    return time.perf_counter() - began
