"""Thruster allocation: pseudo-inverse, null-space bounded allocation, envelope, motor power."""

import numpy as np
import pytest
from scipy.optimize import linprog

from geoauv.allocation import Allocator, axis_envelope, thrust_to_power
from geoauv.vehicle import Vehicle

NET = 24.987 - 22.241


def test_hold_at_45_degrees_by_hand(lauv):
    # Pitched +45 deg at rest: compensate P = (W - B)(-s, 0, c) and the couple -B z_B... :
    # sigma = ((B-W) s, 0, -(B-W) c ... ) with s = c = sqrt(1/2); by hand from the rows of T:
    # XL: u5 + u6 = -sigma_1 ... here sigma_1 = -(B-W) s  ->  u5 + u6 = (B - W) s.
    s = np.sqrt(0.5)
    sigma = np.array([-NET * s, 0, NET * s, 0, 24.987 * 0.001 * s, 0])
    u = Allocator(lauv).pseudo_inverse(sigma)
    assert u[4] + u[5] == pytest.approx(NET * s)
    assert u[0] + u[1] + u[2] + u[3] == pytest.approx(-NET * s)
    front, rear = u[0] + u[3], u[1] + u[2]
    assert 0.0795 * (front - rear) - 0.08 * (u[4] + u[5]) == pytest.approx(sigma[4])
    assert lauv.thruster_matrix @ u == pytest.approx(sigma)


def test_bounded_uses_the_null_space(lauv, rng):
    alloc = Allocator(lauv)
    assert alloc.null.shape == (6, 1)
    assert np.allclose(lauv.thruster_matrix @ alloc.null, 0)
    found = 0
    for _ in range(400):
        sigma = lauv.thruster_matrix @ rng.uniform(-1.2, 1.2, 6)
        u0 = alloc.pseudo_inverse(sigma)
        u, ok = alloc.bounded(sigma)
        # Independent feasibility check: a linear program over u with T u = sigma and bounds.
        lp = linprog(np.zeros(6), A_eq=lauv.thruster_matrix, b_eq=sigma,
                     bounds=list(zip(*lauv.thrust_limits, strict=True)), method="highs")
        assert ok == (lp.status == 0)
        if ok:
            assert lauv.thruster_matrix @ u == pytest.approx(sigma, abs=1e-10)
            assert np.all(u <= lauv.thrust_limits[1] + 1e-9)
            assert np.all(u >= lauv.thrust_limits[0] - 1e-9)
            found += np.any(np.abs(u0) > 1.2)
    assert found > 10  # cases where the pseudo-inverse alone saturates but the null space fits


def test_envelope_by_hand(lauv):
    env = axis_envelope(lauv)
    assert env[0] == pytest.approx([-3.0, 3.0])  # two XL at 1.5 N
    assert env[1] == pytest.approx([0.0, 0.0])  # no sway thruster
    assert env[2] == pytest.approx([-4.8, 4.8])  # four RCX at 1.2 N
    assert env[3] == pytest.approx([-4 * 1.2 * 0.0805, 4 * 1.2 * 0.0805])
    assert env[5] == pytest.approx([-2 * 1.5 * 0.095, 2 * 1.5 * 0.095])


def test_thrust_to_power_inverts_the_curve(lauv):
    motor = lauv.thrusters[0].motor
    power, thrust = np.array(motor.curve_power), np.array(motor.curve_thrust)
    moving = thrust != 0
    back = thrust_to_power(power, thrust, thrust[moving])
    assert back == pytest.approx(power[moving])
    # Between the points (25 apart) the linear interpolation of the documented law
    # max sign(p) ((|p| - 10)/90)^2 is within 3 units of power.
    p = np.array([-90, -60, -40, 30, 60, 85.0])
    law = np.sign(p) * motor.max_thrust * ((np.abs(p) - 10) / 90) ** 2
    assert thrust_to_power(power, thrust, law) == pytest.approx(p, abs=3.0)
    assert thrust_to_power(power, thrust, 0.0) == 0.0
    tiny = thrust_to_power(power, thrust, np.array([-1e-6, 1e-6]))
    assert tiny == pytest.approx([-10, 10], abs=0.01)  # the dead band's edges


def test_null_plane_allocation_is_exact_against_scipy():
    """Eight thrusters of rank 6 (the BlueROV2 Heavy): a null plane. Inside the limits the
    compiled least move equals scipy's QP (SLSQP, started feasible from HiGHS) in norm and is
    feasible exactly when HiGHS finds the polygon non-empty; beyond them its worst thrust
    share equals HiGHS's linear program's optimum."""
    from scipy.optimize import minimize

    from geoauv.core import allocation as kernels

    a = Allocator(Vehicle.load("bluerov2-heavy"))
    assert a.null.shape[1] == 2
    compiled = kernels.allocation(a.pinv, a.null, a.low, a.high)
    rng = np.random.default_rng(28)
    scale = np.maximum(a.high, -a.low)
    inside = outside = 0
    for _ in range(150):
        sigma = rng.normal(size=6) * np.array([80, 80, 100, 20, 12, 20]) * rng.uniform(0.2, 1.6)
        u0 = a.pseudo_inverse(sigma)
        u, ok = a.bounded(sigma)
        lp = linprog(np.zeros(2), A_ub=np.vstack((a.null, -a.null)),
                     b_ub=np.r_[a.high - u0, u0 - a.low], bounds=[(None, None)] * 2,
                     method="highs")
        assert ok == (lp.status == 0)
        assert np.allclose(a.matrix @ u, a.matrix @ u0, atol=1e-9)
        if ok:
            inside += 1
            cons = [{"type": "ineq", "fun": lambda z, u0=u0: a.high - (u0 + a.null @ z)},
                    {"type": "ineq", "fun": lambda z, u0=u0: (u0 + a.null @ z) - a.low}]
            qp = minimize(lambda z: z @ z, lp.x, jac=lambda z: 2 * z, constraints=cons,
                          method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
            assert np.linalg.norm(u - u0) == pytest.approx(np.linalg.norm(qp.x), abs=1e-6)
            assert np.all(u <= a.high + 1e-8) and np.all(u >= a.low - 1e-8)
        else:
            outside += 1
            mine = u0.copy()
            kernels.least_violation(compiled, mine)
            best = a._least_violation(u0)
            assert np.max(np.abs(mine) / scale) == pytest.approx(np.max(np.abs(best) / scale),
                                                                 rel=1e-9)
    assert inside > 20 and outside > 20
