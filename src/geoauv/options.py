"""The vocabulary of the command line shared with the library: choices and defaults.

Imported by the sub-commands to build their parsers (``geoauv SUB --help`` must not import
numba, scipy, sympy or matplotlib: docs/performance.md, "Start-up") and by the library modules
that own each meaning (the names re-exported there). Plain Python only.
"""

CONTROLS = ("open", "lqr", "pd")  # geoauv.control.flight: the controllers
DEFAULT_CONTROL = "lqr"  # every command that flies a plan
FEEDBACKS = ("truth", "onboard")  # geoauv.control.flight: what the controller measures
IMUS = ("gyro1", "imu3")  # geoauv.sensing.onboard: the onboard rate sensors
PROFILE_CHOICES = ("time-optimal", "quintic", "cubic")  # geoauv.planner: time scalings
DEFAULT_RTOL = 1e-12  # geoauv.runner: open-loop flights amplify integration error
FLIGHT_RTOL = 1e-9  # geoauv.control.flight.FlightSettings' default (a test keeps them equal)
DEFAULT_DISTURBANCE_GAIN = 1.0  # geoauv.control.disturbance: the observer's share per step
# geoauv.control.lqr.Weights' defaults (position_m, attitude_deg, velocity_m_s, rate_deg_s,
# thrust_n, terminal): shown in --lqr-scales' help; a test keeps the two equal.
DEFAULT_LQR_SCALES = (0.005, 0.5, 0.05, 5.0, 0.3, 10.0)
MOTION_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")  # the six body axes


def random_flight(control: str, feedback: str, jitter_s: float,
                  noise: tuple[float, float]) -> bool:
    """Whether a flight draws anything from its seed (geoauv.control.flight): the commands'
    delays (jitter), the truth feedback's noise or the onboard sensors' (the open loop reads
    neither). ``mission run --seed`` is refused without, and robust's reproduce line leaves
    it out."""
    return bool(jitter_s) or (control != "open" and (feedback == "onboard" or any(noise)))
