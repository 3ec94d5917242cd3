"""``geoauv vehicle-sim``, ``station``, ``replay`` and ``log export``: the ground station."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from geoauv.commands.args import (
    add_vehicle_argument,
    add_vehicle_override,
    number,
    parse_pose,
    vehicle_ref,
)
from geoauv.commands.flight_args import LATENCY_S, SEED, add_learning_arguments, lqr_scales
from geoauv.errors import InputError, attributed
from geoauv.ranges import Range

if TYPE_CHECKING:  # asyncio, the vehicle (numpy) and the station: imported by the runs
    from geoauv.station.mission_flight import Law
    from geoauv.vehicle import Vehicle

DOCS = "Guide: docs/station.md; the byte protocol: docs/protocol.md."
TOKEN_ENV = "GEOAUV_STATION_TOKEN"


def register(sub: argparse._SubParsersAction) -> None:
    sim = sub.add_parser("vehicle-sim", help="run the virtual LAUV behind a TCP port",
                         description="The virtual LAUV: full dynamics in real time, the "
                         "maneuvers of thesis Table 6 through the thruster model, simulated "
                         "HiTechnic gyro and accelerometer, telemetry at 100 Hz, and a 0.5 s "
                         "watchdog that stops all motors and tells the station. " + DOCS,
                         epilog="example: geoauv vehicle-sim --listen 127.0.0.1:5760")
    sim.add_argument("--listen", default="127.0.0.1:5760", metavar="HOST:PORT",
                     help="address to listen on (default 127.0.0.1:5760; port 0: any free)")
    sim.add_argument("--allow-remote", action="store_true",
                     help="allow --listen on an address other than loopback (anyone who can "
                     "reach it can then command the vehicle)")
    add_vehicle_argument(sim)
    sim.add_argument("--maneuvers", metavar="FILE", help="maneuver map (default: Table 6)")
    sim.add_argument("--start", default="0,0,1,0,0,0", metavar="x,y,z,roll,pitch,yaw",
                     help="start pose at rest, m and deg (default 0,0,1,0,0,0: 1 m deep)")
    sim.add_argument("--latency", type=number(LATENCY_S), default=0.0, metavar="S",
                     help="the link's latency: every frame reaches the station this late "
                     "(rounded to the 10 ms telemetry tick), as mission run --latency "
                     "simulates it (default 0)")
    sim.add_argument("--jitter", type=number(LATENCY_S), default=0.0, metavar="S",
                     help="every motor command takes effect a random 0..S after it arrives "
                     "(uniform, from --seed), as mission run --jitter (default 0)")
    sim.add_argument("--seed", type=number(SEED), default=0, help="jitter seed (default 0)")
    sim.set_defaults(run=run_sim)

    st = sub.add_parser("station", help="the ground station: gamepad teleoperation in a web page",
                        description="Serve the ground-station page on 127.0.0.1 and connect to "
                        "the vehicle. The page reads a gamepad (W3C standard layout) or the "
                        "keyboard, sends the maneuver of the held buttons at a fixed rate, and "
                        "shows the link, the maneuver, the motor powers and the live "
                        "orientation. Every session is recorded (MCAP). The page is opened "
                        "through the URL the station prints, which carries the session's "
                        "token (?token=...): without it the page is refused, so other web "
                        "pages and other users of the machine cannot drive the vehicle. "
                        + DOCS,
                        epilog="example: geoauv station --link tcp://127.0.0.1:5760 --open "
                        "(opens http://127.0.0.1:8760/?token=... in the browser)")
    add_link_arguments(st)
    st.add_argument("--record", metavar="FILE.mcap",
                    help="recording (default runs/sessions/session-DATE.mcap); an existing "
                    "file is refused unless --force")
    st.add_argument("--force", action="store_true",
                    help="replace an existing --record file (it is kept if the run fails "
                    "or records nothing)")
    st.add_argument("--open", action="store_true",
                    help="open the page (the printed URL, with its token) in a browser")
    st.add_argument("--pad-profile", metavar="FILE.toml",
                    help="proportional control's pad profile: read at start when it exists, "
                    "written by the page's mapping screen (default runs/pad-profile.toml)")
    st.set_defaults(run=run_station_cmd)

    rp = sub.add_parser("replay", help="play a recorded session back into the station page",
                        description="Serve the station page and play a recording (MCAP) "
                        "into it at its recorded pace. " + DOCS)
    rp.add_argument("log", metavar="LOG.mcap")
    rp.add_argument("--speed", type=number(Range("x", 0.0, 1000.0, open_low=True)),
                    default=1.0, help="playback speed (default 1)")
    rp.add_argument("--salvage", action="store_true",
                    help="play what can be recovered from a damaged recording")
    add_http_arguments(rp)
    rp.set_defaults(run=run_replay)

    lg = sub.add_parser("log", help="recorded sessions: export to CSV",
                        description="Recorded sessions (MCAP, JSON schemas; Foxglove opens "
                        "them too). " + DOCS)
    lsub = lg.add_subparsers(dest="log_command", required=True, metavar="ACTION")
    ex = lsub.add_parser("export", help="one CSV per topic",
                         description="Write one CSV per topic (telemetry, orientation, truth, "
                         "command, event) with time_s since the first message and wall_time "
                         "(UTC, ISO 8601).")
    ex.add_argument("log", metavar="LOG.mcap")
    ex.add_argument("--out", required=True, metavar="DIR")
    ex.add_argument("--salvage", action="store_true",
                    help="export what can be recovered from a damaged recording (a damaged "
                    "one is otherwise refused: exit 2, with what was recovered and where the "
                    "damage is)")
    ex.set_defaults(run=run_export)


def add_http_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--http", default="127.0.0.1:8760", metavar="HOST:PORT",
                        help="where the page is served (default 127.0.0.1:8760; port 0: any)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="allow --http on an address other than 127.0.0.1 (the token "
                        "is still needed)")
    parser.add_argument("--token-file", metavar="FILE",
                        help="read the page's access token (a secret that the printed URL "
                        "carries, ?token=..., and every request must show) from FILE, its "
                        f"first line; or set ${TOKEN_ENV}; default: a fresh random one per "
                        "session")
    parser.add_argument("--token", help="the token on the command line (readable by every "
                        "user of the machine in ps: prefer --token-file or "
                        f"${TOKEN_ENV})")


def add_link_arguments(parser: argparse.ArgumentParser, vehicle: bool = True) -> None:
    """--link, --maneuvers, --tilt, the page's address; --vehicle unless the caller adds it."""
    parser.add_argument("--link", required=True, metavar="URL",
                        help="tcp://HOST:PORT (virtual LAUV), serial:///dev/ttyUSB0[?baud=N] "
                        "or serial://<pyserial URL> (XBee), nxt://usb or nxt://bluetooth[/ADDR]")
    if vehicle:
        add_vehicle_argument(parser)
    parser.add_argument("--maneuvers", metavar="FILE", help="maneuver map (default: Table 6)")
    parser.add_argument("--tilt", choices=("atan2", "thesis"), default="atan2",
                        help="roll/pitch from the accelerometer: atan2 (exact at rest) or the "
                        "thesis's 0.45 x of raw counts (default atan2)")
    parser.add_argument("--take-over", action="store_true",
                        help="take command of a virtual vehicle another station commands "
                        "(otherwise this station watches until that one leaves)")
    add_http_arguments(parser)


def parse_address(text: str, what: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or int(port) > 65535:
        raise InputError(f"{what} {text}: expected HOST:PORT with a port 0..65535")
    return host, int(port)


def is_loopback(host: str) -> bool:
    """localhost or an address of 127.0.0.0/8 or ::1."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def http_access(args: argparse.Namespace) -> tuple[str, int, str]:
    """(host, port, token) of --http, --allow-remote and --token."""
    from geoauv.station.access import new_token

    host, port = parse_address(args.http, "--http")
    if not is_loopback(host) and not args.allow_remote:
        raise InputError(f"--http {args.http}: serving beyond 127.0.0.1 needs --allow-remote")
    token, source = given_token(args)
    if token is not None and len(token) < 8:
        raise InputError(f"{source}: {len(token)} characters: expected at least 8")
    return host, port, token or new_token()


def given_token(args: argparse.Namespace) -> tuple[str | None, str]:
    """The token of --token, --token-file or $GEOAUV_STATION_TOKEN (in that order) and where
    it came from; (None, "") for none."""
    import os

    if args.token is not None:
        return args.token, "--token"
    if getattr(args, "token_file", None):
        try:
            text = Path(args.token_file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"--token-file {args.token_file}: cannot read: "
                             f"{getattr(exc, 'strerror', None) or exc}") from None
        lines = text.splitlines()
        return (lines[0].strip() if lines else ""), f"--token-file {args.token_file}"
    if os.environ.get(TOKEN_ENV):
        return os.environ[TOKEN_ENV].strip(), f"${TOKEN_ENV}"
    return None, ""


def run_sim(args: argparse.Namespace) -> int:
    from geoauv.station.maneuvers import load_map
    from geoauv.station.protocol import carried
    from geoauv.station.virtual import LinkDelay, VirtualVehicle, run_virtual
    from geoauv.vehicle import Vehicle

    host, port = parse_address(args.listen, "--listen")
    if not is_loopback(host) and not args.allow_remote:
        raise InputError(f"--listen {args.listen}: listening beyond loopback lets anyone who "
                         "can reach it command the vehicle: add --allow-remote")
    if args.seed and not args.jitter:
        raise InputError(f"--seed {args.seed} without --jitter: expected --jitter S > 0 (the "
                         "seed draws the commands' random delays; nothing else is random)")
    vehicle = carried(Vehicle.load(args.vehicle))
    sim = VirtualVehicle(vehicle, load_map(args.maneuvers, vehicle),
                         tuple(parse_pose(args.start, "--start")))

    delay = LinkDelay(args.latency, args.jitter, int(args.seed))
    link = (f", latency {delay.latency_s:g} s, jitter {delay.jitter_s:g} s"
            if delay.latency_s or delay.jitter_s else "")

    def ready(bound: int) -> None:
        print(f"virtual {vehicle.name} listening on tcp://{host}:{bound} (telemetry 100 Hz, "
              f"watchdog 0.5 s{link}); Ctrl-C to stop", flush=True)

    with attributed(f"--listen {args.listen}"):
        run_virtual(sim, host, port, ready, delay)
    print("vehicle-sim: stopped", flush=True)
    return 0


def make_station(args: argparse.Namespace, vehicle: Vehicle, record: Path, force: bool = False,
                 profile: Path | None = None):
    """The link of --link and the station around it, for ``vehicle`` and its maneuver map,
    recording to ``record`` (created only once the arguments are known to be good; an existing
    file is replaced, on success only, when ``force``); the gyro calibrated as long as the
    offline flights assume (sensing/onboard.CALIBRATION_S)."""
    from geoauv.sensing.estimator import Estimator
    from geoauv.sensing.onboard import CALIBRATION_S
    from geoauv.station.links import open_link
    from geoauv.station.maneuvers import load_map
    from geoauv.station.proportional import load_profile
    from geoauv.station.protocol import carried
    from geoauv.station.recording import Recorder
    from geoauv.station.server import Station

    carried(vehicle)
    table = load_map(args.maneuvers, vehicle)
    try:  # a bad pad profile is refused before the recording exists
        load_profile(profile)
    except InputError as exc:  # the file's line, with the option that named it
        exc.source = f"--pad-profile {exc.source}"
        raise
    host, _, token = http_access(args)
    link = open_link(args.link, vehicle, table)
    link.take_over = args.take_over
    return Station(link, vehicle, table, Recorder(record, force),
                   Estimator(method=args.tilt, calibration_s=CALIBRATION_S), token, host,
                   profile)


def default_record(prefix: str) -> Path:
    from datetime import datetime

    return Path("runs/sessions") / f"{prefix}-{datetime.now():%Y%m%d-%H%M%S}.mcap"


def run_station_cmd(args: argparse.Namespace) -> int:
    import asyncio
    import webbrowser

    from geoauv.station.server import run_station
    from geoauv.vehicle import Vehicle

    host, port, _ = http_access(args)
    station = make_station(args, Vehicle.load(args.vehicle),
                           Path(args.record) if args.record else default_record("session"),
                           args.force, Path(args.pad_profile or "runs/pad-profile.toml"))
    recorder = station.recorder

    def ready(url: str) -> None:
        print(f"station: link {args.link}; page {url}; recording {recorder.path}; Ctrl-C to "
              "stop", flush=True)
        if args.open:
            webbrowser.open(url)

    from geoauv.station.mission_flight import settle_memory

    try:
        with contextlib.suppress(KeyboardInterrupt):
            settle_memory()
            asyncio.run(run_station(station, host, port, ready, signals=True))
    finally:
        recorder.discard_if_empty()
    print("station: stopped", flush=True)
    return 0


def run_replay(args: argparse.Namespace) -> int:
    import asyncio

    from geoauv.station.maneuvers import load_map
    from geoauv.station.replay import ReplayLink
    from geoauv.station.server import Station, run_station
    from geoauv.vehicle import Vehicle

    if not args.speed > 0:
        raise InputError(f"--speed {args.speed}: expected a positive factor")
    host, port, token = http_access(args)
    link = ReplayLink(args.log, args.speed, args.salvage)
    vehicle = Vehicle.load("lauv")
    station = Station(link, vehicle, load_map(None, vehicle), None, None, token, host)

    async def main() -> None:
        def ready(url: str) -> None:
            print(f"replaying {args.log} ({link.count} messages) at x{args.speed}: "
                  f"page {url}", flush=True)

        await run_station(station, host, port, ready, signals=True,
                          until=asyncio.ensure_future(_ended(link, station)))

    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(main())
    print("replay: stopped", flush=True)
    return 0


async def _ended(link, station, grace: float = 2.0) -> None:
    """The replay has played to its end and no page is open (with a page open it waits at
    the end: the timeline can go back)."""
    import asyncio

    while True:
        await link.finished.wait()
        await asyncio.sleep(grace)
        if link.finished.is_set() and not station.sockets:
            return


def run_export(args: argparse.Namespace) -> int:
    from geoauv.station.recording import export_csv

    for path in export_csv(args.log, args.out, args.salvage):
        print(f"wrote {path}")
    return 0


def add_fly_parser(msub: argparse._SubParsersAction) -> None:
    """``mission fly``, registered under ``mission``."""
    fl = msub.add_parser("fly", help="stream a planned mission's motor commands to a vehicle",
                         description="Plan and allocate the mission, then stream its motor "
                         "commands (NXT power, 20 Hz) to the vehicle through the link at their "
                         "times, closed loop under --control (default lqr) or open loop with "
                         "--control open; record the session, and save the planned against "
                         "the measured attitude (and, on the virtual vehicle, position): "
                         "DIR/flight.csv, flight.png, summary.json, session.mcap. The station "
                         "page is served meanwhile, with a STOP button; the vehicle's watchdog "
                         "stops it if the station goes quiet. Start the virtual vehicle at the "
                         "mission's start pose (vehicle-sim --start). Exit code 1 when the flight "
                         "was stopped before the plan's end (STOP, a disarm, lost telemetry, a "
                         "restarted vehicle, commands not taken, an attitude lost beyond 30 "
                         "deg). " + DOCS,
                         epilog="example: geoauv vehicle-sim --listen 127.0.0.1:5760 & "
                         "geoauv mission fly mission1 --link tcp://127.0.0.1:5760 --out runs/fly1")
    fl.add_argument("mission", metavar="NAME|FILE")
    fl.add_argument("--out", required=True, metavar="DIR")
    add_vehicle_override(fl)
    add_link_arguments(fl, vehicle=False)
    from geoauv.options import CONTROLS, DEFAULT_CONTROL

    fl.add_argument("--control", choices=CONTROLS, default=DEFAULT_CONTROL,
                    help="open: stream the plan's powers; lqr / pd: fly it closed loop on the "
                    "live estimate (tilt, gyro, depth sensor) at 20 Hz, docs/control.md "
                    f"(default {DEFAULT_CONTROL})")
    fl.add_argument("--latency", type=number(LATENCY_S), default=0.0, metavar="S",
                    help="the link's latency, the age of a telemetry frame when it arrives "
                    "(as mission run --latency; the station adds how long ago the newest "
                    "frame came): LQR's delay margin is checked against it before the flight, "
                    "and --predict predicts over it (default 0)")
    fl.add_argument("--jitter", type=number(LATENCY_S), default=0.0, metavar="S",
                    help="the link's command jitter: a command takes effect up to S after it "
                    "is sent (as mission run --jitter), counted by the delay margin "
                    "(default 0)")
    fl.add_argument("--predict", action="store_true",
                    help="LQR: act on the error predicted over the measured delay by the "
                    "disturbance observer's learnt model, as mission run --predict "
                    "(docs/control.md, 'Latency')")
    fl.add_argument("--identified", type=vehicle_ref, metavar="NAME|FILE",
                    help="LQR: the vehicle an identification found, as mission run "
                    "--identified (the Kalman filter predicts with it; the observer keeps its "
                    "responsiveness on the axes the gyro does not measure)")
    fl.add_argument("--margin-gains", action="store_true",
                    help="LQR: soften the attitude and rate scales of its weights (x1 to x4) "
                    "to the stiffest whose delay margin covers --latency and --jitter, chosen "
                    "before the link is used and printed, as mission run --margin-gains "
                    "(docs/control.md, 'Latency')")
    add_learning_arguments(fl)
    fl.set_defaults(run=run_fly)


def run_fly(args: argparse.Namespace) -> int:
    from geoauv.output import OutputFolder

    with OutputFolder(args.out) as folder:  # staged: a failed flight leaves no --out behind
        result = _fly(args, folder)
    _print_flight(args, result)  # once the files are in --out
    return _flight_status(result)


def _fly(args: argparse.Namespace, folder: Path) -> dict:
    """Plan, fly and write the flight into ``folder``; its summary."""
    from geoauv.jsontext import write_json
    from geoauv.progress import stages, write
    from geoauv.runner import plan_mission_ref
    from geoauv.station.mission_flight import STAGES, Serving, Timing, fly_mission

    host, port, _ = http_access(args)
    law = _law(args)
    with stages("mission fly", STAGES) as stage:
        stage("planning")
        planned = plan_mission_ref(args.mission, args.vehicle)
        station = make_station(args, planned.vehicle, folder / "session.mcap", force=True)
        serving = Serving(host, port, args.link, stage, lambda line: write(line, sys.stdout))
        result = fly_mission(planned, station, args.control, folder, serving,
                             Timing(args.latency, args.jitter, args.predict), law)
        write_json(folder / "summary.json", result)
    return result


def _flight_status(result: dict) -> int:
    """0 when the whole plan was flown; 1, with one line on stderr, when the flight was
    stopped before its end (STOP, a disarm, lost telemetry, a restarted vehicle, a stall
    beyond the watchdog, commands not taken, a lost attitude: ``stopped_why``)."""
    if not (result["stopped"] or result.get("stopped_why")):
        return 0
    why, at = result.get("stopped_why") or "STOP", result.get("duration_s", 0.0)
    sys.stderr.write(f"geoauv: mission fly: the flight was stopped at {at:.1f} s, before the "
                     f"plan's end ({why}): exit code 1\n")
    return 1


def _law(args: argparse.Namespace) -> Law:
    """LQR's law over the link (station.mission_flight.Law) from the options, read before
    the link is opened."""
    from geoauv.station.mission_flight import Law

    identified = None
    if args.identified:
        from geoauv.vehicle import Vehicle

        identified = Vehicle.load(args.identified)
    return Law(identified, args.margin_gains, args.learn_inertia, lqr_scales(args))


def _print_flight(args: argparse.Namespace, result: dict) -> None:
    """The summary's lines on the terminal."""
    errors = result.get("max_attitude_error_deg")
    if errors:
        extra = (f", position {result['max_position_error_m']:.3f} m"
                 if "max_position_error_m" in result else "")
        print(f"  flown {result['duration_s']:.1f} s{' (STOPPED)' if result['stopped'] else ''}"
              f": max attitude error roll/pitch/yaw {errors[0]:.2f}/{errors[1]:.2f}/"
              f"{errors[2]:.2f} deg{extra}; wrote {args.out}/flight.csv, flight.png, "
              "summary.json, session.mcap")
    if result.get("stopped_why"):
        print(f"  {result['stopped_why']}")
    written = result.get("command_timing", {}).get("written")
    if written:
        print(f"  command timing: written {written['p50_ms']:.1f} / {written['p99_ms']:.1f} ms "
              f"late (p50 / p99) against the 20 Hz deadlines, "
              f"{result['command_timing']['skipped_steps']} steps skipped")
    if result.get("final_error"):
        fe, me = result["final_error"], result["max_tracking_error"]
        print(f"  {args.control} control: final error position "
              f"{_shown(fe['position_m'], 'm', 3)}, attitude {_shown(fe['attitude_deg'], 'deg', 2)}"
              f", depth {_shown(fe['depth_m'], 'm', 3)}; max attitude "
              f"{_shown(me['attitude_deg'], 'deg', 2)}, depth {_shown(me['depth_m'], 'm', 3)} "
              f"(from the {result['measured_from']})")


def _shown(value: float | None, unit: str, digits: int) -> str:
    """A summary's error with its unit, or n/a where it was not measured (None: no truth
    frames for the position, no depth sensor for the depth)."""
    return "n/a" if value is None else f"{value:.{digits}f} {unit}"
