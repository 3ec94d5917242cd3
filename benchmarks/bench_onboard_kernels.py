"""Where an onboard-feedback LQR flight of mission 3 spends its CPU time, kernel by kernel.

Run: ``PYTHONPATH=src python benchmarks/bench_onboard_kernels.py [--imu gyro1|imu3]
[--repeats N] [--flights N]``. It records the arguments :func:`geoauv.core.loop.fly` is
called with, flies them (CPU time, the minimum of ``repeats``), then times each kernel alone
on the flight's own inputs, in compiled loops: the truth's integration (the states flown,
step by step, under the thrust delivered), the sensors and estimator at every sample, and
the Kalman filter's prediction (state, covariance), correction and model acceleration at
every command, and the whole command (loop._command: those four, the law, the observer and
the allocation). Truth, sensing and the whole command are the loop less its bookkeeping.
The timing loops compile when it starts (a few minutes).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from geoauv.control.flight import FlightSettings, Tracker, fly
from geoauv.core import kalman, loop, onboard
from geoauv.core.allocation import mat_vec
from geoauv.core.lie import exp
from geoauv.runner import plan_mission_ref
from geoauv.vehicle import Vehicle


def cpu_ms(run, repeats: int) -> float:
    """The least CPU time (ms) of ``run()`` over ``repeats`` calls."""
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        run()
        best = min(best, time.process_time() - start)
    return best * 1e3


def recorded(imu: str):
    """(planned, truth, settings, tracker, loop.fly's arguments of one flight, its output)."""
    planned, truth = plan_mission_ref("mission3"), Vehicle.load("lauv")
    settings = FlightSettings(control="lqr", feedback="onboard", imu=imu)
    tracker = Tracker(planned, settings)
    calls = []
    original = loop.fly

    def spy(*args):
        calls.append(args)
        return original(*args)

    loop.fly = spy
    try:
        fly(planned, truth, settings, tracker)
    finally:
        loop.fly = original
    return planned, truth, settings, tracker, calls[0]


def fresh(args):
    """The arguments with a new estimate and filter (fly changes them in place)."""
    y0, schedule, feedback, truth, ctrl, obs, st, tol = args
    onb = feedback.onboard
    onb2 = onb._replace(state=onboard.sensor_state(), filter=kalman.kalman_state())
    return (y0, schedule, feedback._replace(onboard=onb2), truth, ctrl, obs,
            type(st)(*(a.copy() for a in st)), tol)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--imu", default="gyro1", choices=("gyro1", "imu3"))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--flights", type=int, default=0,
                        help="only the CPU time of this many whole flights: least, median, "
                             "mean (issue 25's 'mean of 25 flights'; nothing compiles)")
    options = parser.parse_args()
    repeats = options.repeats
    planned, truth, settings, tracker, args = recorded(options.imu)
    if options.flights > 0:
        times = np.array([cpu_ms(lambda: fly(planned, truth, settings, tracker), 1)
                          for _ in range(options.flights)])
        print(f"LQR, onboard feedback ({options.imu}), mission 3, {options.flights} flights, "
              f"CPU ms: least {times.min():.1f}, median {np.median(times):.1f}, "
              f"mean {times.mean():.1f}")
        return
    print(f"LQR, onboard feedback ({options.imu}), mission 3, CPU ms, least of {repeats}")
    flight = cpu_ms(lambda: fly(planned, truth, settings, tracker), repeats)
    print(f"  geoauv.control.flight.fly (whole flight, with its set-up): {flight:7.1f}")
    kernel = cpu_ms(lambda: loop.fly(*fresh(args)), repeats)
    print(f"  core.loop.fly (the compiled loop alone):                 {kernel:7.1f}")
    out = loop.fly(*fresh(args))
    states, commands, delivered = out[0], out[1], out[2]
    y0, schedule, feedback, flown, ctrl, obs, st, tol = args
    sub = schedule.sub
    steps = commands.shape[0]
    sigmas = np.ascontiguousarray([flown.matrix @ d for d in delivered])
    seen = np.zeros((steps * sub + 1, 13))
    print(f"  truth integration (DOP853, {steps} steps):                   "
          f"{cpu_ms(lambda: _truth(states, sigmas, schedule, flown, tol, seen), repeats):7.1f}")
    _truth(states, sigmas, schedule, flown, tol, seen)
    views = loop._views(steps * sub + 1)
    onb = feedback.onboard

    def sensing():
        fb = feedback._replace(onboard=onb._replace(state=onboard.sensor_state()))
        _sensing(fb, y0, views, seen, sigmas, schedule, flown)

    print(f"  sensors + estimator at {steps * sub} samples:                     "
          f"{cpu_ms(sensing, repeats):7.1f}")
    sensing()
    kal, model = onb.kalman, onb.model
    cases = (("Kalman prediction (RK4 of the model)", _prediction),
             ("Kalman covariance prediction", _covariance),
             ("Kalman correction", _correction),
             ("the model's own acceleration", _own))
    for name, kernel_loop in cases:
        def run(kernel_loop=kernel_loop):
            kernel_loop(kal, kalman.kalman_state(), model, ctrl, feedback, views, commands, sub)
        print(f"  {name + f' at {steps} commands':<58}{cpu_ms(run, repeats):7.1f}")
    history = (commands - ctrl.feedforward, commands)

    def commanding():
        y0_, _, fb, _, ctrl_, obs_, st_, _ = fresh(args)
        _commands(ctrl_, obs_, st_, seen, views, fb, history, sub)

    print(f"  {f'the whole command (filter, law, observer) at {steps} commands':<58}"
          f"{cpu_ms(commanding, repeats):7.1f}")


@njit
def _truth(states, sigmas, schedule, flown, tol, seen):
    """The truth's integration over every step from the state flown, under the force
    delivered."""
    t, sub = schedule.t, schedule.sub
    t_eval = np.empty(sub)
    for k in range(sigmas.shape[0]):
        flown.held.sigma[:] = sigmas[k]
        for j in range(sub):
            t_eval[j] = min(t[k] + schedule.dt * (j + 1) / sub, t[k + 1])
        loop._hold(states[k], (t[k], t[k + 1]), t_eval, (flown.body, flown.held), tol, seen,
                   k * sub + 1)


@njit
def _sensing(fb, y0, views, seen, sigmas, schedule, flown):
    """The sensors and estimator at every sample of the flown states."""
    t, sub = schedule.t, schedule.sub
    t_eval = np.empty(sub)
    loop._calibrate(fb, y0, views)
    onb, plan = (fb.onboard.sensors, fb.onboard.state), (fb.plan_pose, fb.plan_twist)
    for k in range(sigmas.shape[0]):
        flown.held.sigma[:] = sigmas[k]
        for j in range(sub):
            t_eval[j] = min(t[k] + schedule.dt * (j + 1) / sub, t[k + 1])
        loop._sense(onb, plan, seen, views, (k * sub + 1, (k + 1) * sub + 1, sub, fb.lag),
                    t_eval, (flown.body, flown.held.sigma))


@njit
def _commands(ctrl, obs, st, seen, views, feedback, history, sub):
    """Every command of the flight from its own samples and estimates (loop._command: the
    Kalman filter's prediction and correction, the law, the observer, the allocation)."""
    for k in range(ctrl.feedforward.shape[0]):
        loop._command(ctrl, obs, st, (k, max(0, k * sub - feedback.lag), sub), seen, views,
                      feedback, history)


@njit
def _prediction(kal, state, model, ctrl, feedback, views, commands, sub):
    poses, twists = feedback.plan_pose, feedback.plan_twist
    prior, sigma = np.empty(12), np.empty(6)
    for k in range(1, commands.shape[0]):
        mat_vec(ctrl.matrix, commands[k - 1], sigma)
        s0, s1 = (k - 1) * sub, k * sub
        kalman.propagate(model, sigma, state.x, (poses[s0], twists[s0]),
                         (poses[s1], twists[s1]), kal.dt, prior)


@njit
def _covariance(kal, state, model, ctrl, feedback, views, commands, sub):
    twists = feedback.plan_twist
    prior = np.zeros(12)
    for k in range(1, commands.shape[0]):
        kalman.predict(kal, state, k - 1, commands[k - 1] - ctrl.feedforward[k - 1], prior,
                       True, np.ascontiguousarray(twists[(k - 1) * sub, 3:]),
                       (np.zeros(3), np.zeros(3), np.zeros(3)))


@njit
def _correction(kal, state, model, ctrl, feedback, views, commands, sub):
    poses, twists = feedback.plan_pose, feedback.plan_twist
    accel = np.zeros(3)
    for k in range(commands.shape[0]):
        i = max(0, k * sub - feedback.lag)
        kalman.correct(kal, state, poses[i], twists[i], views[2][i], views[3][i], views[4][i],
                       accel)


@njit
def _own(kal, state, model, ctrl, feedback, views, commands, sub):
    poses, twists = feedback.plan_pose, feedback.plan_twist
    accel = np.zeros(3)
    for k in range(1, commands.shape[0]):
        i = max(0, k * sub - feedback.lag)
        kalman.own_acceleration(model, ctrl.matrix, commands[k - 1],
                                poses[i] @ exp(state.x[:6]), twists[i] + state.x[6:], accel)


if __name__ == "__main__":
    main()
