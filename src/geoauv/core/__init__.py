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


def reference_only() -> bool:
    """True when GEOAUV_REFERENCE=1 asks for the pure-Python reference path everywhere."""
    return os.environ.get("GEOAUV_REFERENCE", "") == "1"
