"""The BlueROV2 Heavy (vehicles/bluerov2-heavy.toml) against its sources.

The independent check of issue 27: von Benzon et al. 2022's model written here from their
Table A1 in the Fossen form M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau (Fossen 2011,
eqs. 3.x, 6.43, 4.6) with Euler-angle kinematics, integrated by scipy's ``solve_ivp``, under
the same eight thrusts as geoauv's simulation (quaternions on SE(3), its own integrator).
Nothing of geoauv's model is used on the Fossen side: only the thrust table is shared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from geoauv.simulate import Start, Tolerance, simulate
from geoauv.vehicle import Vehicle

# ---- von Benzon et al. 2022, Table A1 (typed from the paper's table, g = 9.82) --------------
MASS, G, RHO, VOLUME = 13.5, 9.82, 1000.0, 0.0134
INERTIA = np.array([0.26, 0.23, 0.37])
R_B = np.array([0.0, 0.0, -0.01])
ADDED = np.array([6.36, 7.12, 18.68, 0.189, 0.135, 0.222])
LINEAR = np.array([13.7, 0.0, 33.0, 0.0, 0.8, 0.0])
QUADRATIC = np.array([141.0, 217.0, 190.0, 1.19, 0.47, 1.5])
# T1-T4 at (+-0.156, +-0.111, 0.085) at 45 deg in the horizontal plane, T5-T8 at
# (+-0.12, +-0.218, 0) along z; signs as ArduSub's SUB_FRAME_VECTORED_6DOF factors.
H = 1.0 / np.sqrt(2.0)
THRUSTERS = [((0.156, 0.111, 0.085), (-H, H, 0)), ((0.156, -0.111, 0.085), (-H, -H, 0)),
             ((-0.156, 0.111, 0.085), (H, H, 0)), ((-0.156, -0.111, 0.085), (H, -H, 0)),
             ((0.12, 0.218, 0), (0, 0, 1)), ((0.12, -0.218, 0), (0, 0, 1)),
             ((-0.12, 0.218, 0), (0, 0, 1)), ((-0.12, -0.218, 0), (0, 0, 1))]


def skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def fossen_rhs(tau_of_t):
    """d/dt (eta, nu) of the Fossen-form model, eta = (x, y, z, phi, theta, psi)."""
    m_rb = np.diag([MASS] * 3 + list(INERTIA))
    m_a = np.diag(ADDED)
    m_inv = np.linalg.inv(m_rb + m_a)
    w, b = MASS * G, RHO * VOLUME * G

    def rhs(t, y):
        phi, th, psi = y[3:6]
        nu = y[6:]
        v1, v2 = nu[:3], nu[3:]
        c_rb = np.block([[np.zeros((3, 3)), -MASS * skew(v1)],
                         [-MASS * skew(v1), -skew(INERTIA * v2)]])
        a1, a2 = ADDED[:3] * v1, ADDED[3:] * v2
        c_a = np.block([[np.zeros((3, 3)), -skew(a1)], [-skew(a1), -skew(a2)]])
        d = np.diag(LINEAR + QUADRATIC * np.abs(nu))
        sphi, cphi, sth, cth = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
        xb, yb, zb = R_B
        g = np.array([(w - b) * sth, -(w - b) * cth * sphi, -(w - b) * cth * cphi,
                      yb * b * cth * cphi - zb * b * cth * sphi,
                      -zb * b * sth - xb * b * cth * cphi,
                      xb * b * cth * sphi + yb * b * sth])
        nu_dot = m_inv @ (tau_of_t(t) - (c_rb + c_a) @ nu - d @ nu - g)
        cpsi, spsi = np.cos(psi), np.sin(psi)
        rot = np.array([[cpsi * cth, -spsi * cphi + cpsi * sth * sphi,
                         spsi * sphi + cpsi * cphi * sth],
                        [spsi * cth, cpsi * cphi + sphi * sth * spsi,
                         -cpsi * sphi + sth * spsi * cphi],
                        [-sth, cth * sphi, cth * cphi]])
        t_mat = np.array([[1, sphi * np.tan(th), cphi * np.tan(th)], [0, cphi, -sphi],
                          [0, sphi / cth, cphi / cth]])
        return np.concatenate((rot @ v1, t_mat @ v2, nu_dot))

    return rhs


def thrust_table():
    """Eight thrusts (N) at t = 0, 5, 10, 15, 20 s, interpolated linearly: surge with yaw,
    a dive with roll and pitch, sway; within the T200's 16 V limits."""
    times = np.array([0.0, 5.0, 10.0, 15.0, 20.0])
    rows = np.array([[20, 15, 25, 18, 5, -3, 8, 2], [-10, 30, 12, -8, 25, 20, 15, 30],
                     [35, -20, -15, 30, -5, 10, -12, 4], [0, 0, 10, 10, -20, -25, 5, 0],
                     [5, 5, 5, 5, 0, 0, 0, 0]], dtype=float)
    return times, rows


def test_geoauv_agrees_with_a_plain_fossen_model_over_20_s():
    times, rows = thrust_table()
    tmat = np.column_stack([np.r_[d, np.cross(r, d)] for r, d in THRUSTERS])

    def tau(t):
        return tmat @ np.array([np.interp(t, times, rows[:, k]) for k in range(8)])

    start = np.array([0.0, 0.0, 5.0])
    rhs = fossen_rhs(tau)
    y = np.concatenate((start, np.zeros(9)))
    samples = []
    for t0, t1 in zip(times[:-1], times[1:], strict=True):  # one solve per linear piece
        sol = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=1e-12, atol=1e-12,
                        t_eval=np.linspace(t0, t1, 6)[1:])
        samples.append(sol.y.T)
        y = sol.y[:, -1]
    fossen = np.vstack(samples)
    t_eval = np.concatenate([np.linspace(a, b, 6)[1:] for a, b in zip(times[:-1], times[1:],
                                                                        strict=True)])
    ours = simulate(Vehicle.load("bluerov2-heavy"), (times, rows), 20.0, Start(start),
                    Tolerance(1e-12, 1e-12), t_eval=t_eval, stop_at_surface=False)
    assert np.abs(ours.position - fossen[:, :3]).max() < 1e-6
    turn = ours.euler - fossen[:, 3:6]
    assert np.abs(np.angle(np.exp(1j * turn))).max() < 1e-6  # the yaw wraps: it turns 3 times
    assert np.abs(ours.body_velocity - fossen[:, 6:]).max() < 1e-6
    assert np.abs(fossen[-1, :3] - start).max() > 1.0  # it went somewhere: metres, not mm


def test_shipped_file_matches_table_a1():
    v = Vehicle.load("bluerov2-heavy")
    np.testing.assert_allclose(np.diag(v.metric), np.r_[[MASS] * 3, INERTIA] + ADDED)
    np.testing.assert_allclose(v.drag, QUADRATIC)
    np.testing.assert_allclose(v.linear_drag, LINEAR)
    assert v.weight == pytest.approx(MASS * G) and v.buoyancy == pytest.approx(RHO * VOLUME * G)
    assert len(v.thrusters) == 8 and np.linalg.matrix_rank(v.thruster_matrix) == 6


def test_terminal_surge_speed_at_85_newtons():
    """141 v^2 + 13.7 v = 85 by the quadratic formula: 0.7294 m/s (paper: 0.72 measured)."""
    v = Vehicle.load("bluerov2-heavy")
    expected = (-13.7 + np.sqrt(13.7**2 + 4 * 141.0 * 85.0)) / (2 * 141.0)
    assert v.terminal_speed(0, 85.0) == pytest.approx(expected, rel=1e-12)
    assert round(expected, 2) == 0.73


T200 = Path("/work/shared/peers/bluerov2/T200-Public-Performance-Data-10-20V-September-2019.xlsx")


@pytest.mark.skipif(not T200.exists(), reason="Blue Robotics' T200 data not on this machine")
def test_thrust_curve_is_the_t200_16_volt_data():
    import sys

    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from t200_curve import t200_table

    data = dict(t200_table(str(T200), 16))
    motor = Vehicle.load("bluerov2-heavy").thrusters[0].motor
    assert motor.voltage == 16.0
    for power, thrust in zip(motor.curve_power, motor.curve_thrust, strict=True):
        assert thrust == pytest.approx(data[int(1500 + 4 * power)], abs=1e-4)


def test_fully_actuated_every_field_decouples_with_one_thruster_lost():
    """Rank 6 (eight thrusters, or seven): I is everything, so every constant field and its
    nabla~_V V and G^-1 L V are in I (random fields)."""
    from geoauv.decoupling import check_field, families, thruster_inputs

    vehicle = Vehicle.load("bluerov2-heavy")
    rng = np.random.default_rng(27)
    for failed in [(), (1,), (5,)]:
        inputs = thruster_inputs(vehicle, failed)
        assert inputs.rank == 6
        assert [(f.kind, f.span_dimension) for f in families(inputs)] == [("linear subspace", 6)]
        for xi in rng.normal(size=(5, 6)):
            check = check_field(inputs, xi)
            assert check.decoupling and check.reverse_decoupling


def test_front_verticals_lost_sway_decouples_surge_does_not():
    """T5, T6 lost. By hand: a horizontal force (Fx, Fy) of T1-T4 (at z = 0.085 m) comes with
    the moment z (-Fy, Fx) in roll and pitch; T7 and T8 (at x = -0.12, y = +-0.218) give heave
    u7 + u8, roll 0.218 (u7 - u8) and pitch 0.12 (u7 + u8). So without heave (u7 = -u8) they
    can cancel a roll moment but no pitch moment: pure sway (and yaw) forces are in the span,
    a pure surge force is not (it pitches, or heaves)."""
    from geoauv.decoupling import check_field, thruster_inputs

    inputs = thruster_inputs(Vehicle.load("bluerov2-heavy"), (5, 6))
    assert inputs.rank == 5
    surge, sway, yaw = (check_field(inputs, np.eye(6)[k]) for k in (0, 1, 5))
    assert not surge.in_span
    assert sway.decoupling and sway.reverse_decoupling
    assert yaw.decoupling and yaw.reverse_decoupling


BLUEROV_TEXT = Path(__file__).parents[1].joinpath(
    "src/geoauv/vehicles/bluerov2-heavy.toml").read_text()


@pytest.mark.parametrize(("old", "new", "message"), [
    ("linear_translational_kg_per_s = [13.7, 0.0, 33.0]",
     "linear_translational_kg_per_s = [13.7, -1.0, 33.0]",
     r"'drag\.linear_translational_kg_per_s' = \[13\.7, -1\.0, 33\.0\]: expected 3 numbers"),
    ("linear_rotational_kg_m2_per_s = [0.0, 0.8, 0.0]",
     "linear_rotational_kg_m2_per_s = [0.0, 0.8]",
     r"'drag\.linear_rotational_kg_m2_per_s'.*expected a list of 3 numbers"),
    ("voltage_V = 16.0", "voltage_V = 0", r"'motor\.t200\.voltage_V' = 0: expected"),
    ("voltage_V = 16.0", 'voltage_V = "16 V"', r"'motor\.t200\.voltage_V' = '16 V'"),
])
def test_damping_and_voltage_mistakes_are_one_line(tmp_path, old, new, message):
    from geoauv.errors import VehicleFileError

    assert old in BLUEROV_TEXT
    path = tmp_path / "rov.toml"
    path.write_text(BLUEROV_TEXT.replace(old, new, 1))
    with pytest.raises(VehicleFileError, match=message) as info:
        Vehicle.load(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def surge(amount: float):
    from geoauv.motion import KinematicMotion, profile

    return KinematicMotion("surge", np.array([amount, 0, 0, 0, 0, 0.0]), np.eye(4), 1.0,
                           profile("quintic"))


def test_shortest_duration_with_linear_damping_agrees_with_bisection():
    """The closed form (least root of a y^2 + b y = r, y = 1/T) against a bisection on T of
    the allocator's own check (fits), a second method."""
    from geoauv.allocation import Allocator
    from geoauv.feasibility import fits, shortest_duration

    vehicle = Vehicle.load("bluerov2-heavy")
    allocator = Allocator(vehicle)
    motion = surge(4.0)
    best = shortest_duration(vehicle, motion, allocator=allocator)
    low, high = 1.0, 30.0
    for _ in range(40):
        mid = 0.5 * (low + high)
        low, high = (low, mid) if fits(vehicle, allocator, motion.with_duration(mid)) else (mid,
                                                                                           high)
    assert best == pytest.approx(high, rel=1e-3)
    assert fits(vehicle, allocator, motion.with_duration(best * 1.001))
    assert not fits(vehicle, allocator, motion.with_duration(best * 0.99))


def test_time_optimal_with_linear_damping_stays_in_the_limits():
    """The tangent bound keeps every sample of the time-optimal surge inside the limits, and
    it is faster than the quintic's shortest duration."""
    from geoauv.allocation import Allocator
    from geoauv.feasibility import fits, shortest_duration
    from geoauv.topp import time_optimal

    vehicle = Vehicle.load("bluerov2-heavy")
    allocator = Allocator(vehicle)
    prof, duration = time_optimal(vehicle, surge(4.0), allocator=allocator)
    fast = surge(4.0).with_profile(prof).with_duration(duration)
    assert fits(vehicle, allocator, fast, samples=2001)
    assert duration < shortest_duration(vehicle, surge(4.0), allocator=allocator)


def test_transect_is_proven_and_flown_on_wu_2018_within_tolerance():
    """The shipped mission: the continuous proof on the model is exact (the linear damping in
    the feedforward), and the 20 Hz LQR on Wu 2018's parameters ends within 5 cm / 2 deg and
    stays within 10 cm / 5 deg."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.mission import load_mission
    from geoauv.runner import fly as prove
    from geoauv.runner import plan_mission

    planned = plan_mission(load_mission("bluerov2-transect"))
    assert len(planned.plan.motions) == 8 and planned.plan.duration == pytest.approx(120.0)
    proof = prove(planned)
    assert np.abs(proof.sim.position - proof.plan_pose[:, :3, 3]).max() < 1e-6
    result = fly(planned, Vehicle.load("bluerov2-heavy-wu2018"), FlightSettings())
    assert result.final_error["position_m"] <= 0.05 and result.final_error["attitude_deg"] <= 2
    assert result.max_tracking_error["position_m"] <= 0.10
    assert result.max_tracking_error["attitude_deg"] <= 5
    assert np.allclose(result.states[-1, :3], [4.0, 2.0, 0.5], atol=0.05)
