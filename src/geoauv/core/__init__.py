"""The compiled core: one source per equation, run by numba (``cache=True``).

The Python reference of each kernel is the same function run uncompiled (``kernel.py_func``,
or the whole process under ``NUMBA_DISABLE_JIT=1``), never a second copy. Kernels take
NamedTuples of arrays (:class:`~geoauv.core.rigid_body.Body`,
:class:`~geoauv.core.allocation.Allocation`, the forcings
:class:`~geoauv.core.forcing.Held`, ``Tabled`` and ``Planned``, the flight loop's tuples in
:mod:`geoauv.core.loop`).

Modules, lowest first: :mod:`~geoauv.core.lie` (SE(3) exp, log, tracking error),
:mod:`~geoauv.core.rigid_body` (eq. 2.2 / 2.5, restoring force, drag),
:mod:`~geoauv.core.allocation` (bounded T^+ with a null-space line),
:mod:`~geoauv.core.forcing` (sigma(t): held, tabled or a planned motion, eqs. 3.4, 3.5),
:mod:`~geoauv.core.integrator` (DOP853 as scipy's, RK4 hold), :mod:`~geoauv.core.laws`
(LQR, PD, disturbance observer) and :mod:`~geoauv.core.loop` (the command-rate flight).
"""

import os
from pathlib import Path


def reference_only() -> bool:
    """True when GEOAUV_REFERENCE=1 asks for the pure-Python reference path everywhere."""
    return os.environ.get("GEOAUV_REFERENCE", "") == "1"


def drop_stale_caches(folder: Path | None = None) -> int:
    """Delete the kernels' numba caches (``__pycache__/*.nbi`` and ``*.nbc`` beside the
    sources) older than the newest source of the compiled core; the number deleted.

    numba checks a cached kernel against its own file only, but a kernel compiles in the
    functions it calls from other modules (``loop.fly`` runs ``laws.observe``): after an edit
    of laws.py alone the cached loop would go on running the old law, with no error. Run at
    import, before any kernel loads. A cache folder that cannot be written is left alone (an
    installed package's files all change together); ``NUMBA_CACHE_DIR`` is the user's own.
    """
    folder = folder or Path(__file__).parent
    cache = folder / "__pycache__"
    if os.environ.get("NUMBA_CACHE_DIR") or not cache.is_dir():
        return 0
    newest = max(source.stat().st_mtime for source in folder.glob("*.py"))
    dropped = 0
    for path in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
        try:
            if path.stat().st_mtime < newest:
                path.unlink()
                dropped += 1
        except OSError:  # gone already (another process), or read-only
            continue
    return dropped


drop_stale_caches()
