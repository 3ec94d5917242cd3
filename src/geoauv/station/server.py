"""The ground station: a web page on 127.0.0.1 between the gamepad and the vehicle.

The page (``static/``) reads the pad through the browser's Gamepad API (or the keyboard) and
sends, at a fixed rate, either the maneuver of the held buttons (thesis Table 6, the default)
or the stick and trigger deflections (proportional control, station/proportional.py); the
station forwards each as a frame on the link, and only while it is **armed**: disarmed, it
sends heartbeats (motors off, watchdog fed). STOP (button, key, pad button) sends Stop and
disarms until re-armed; link loss, pad loss (the page says so) and a quiet page disarm too.

Timers, not message arrival, watch both ways (``HEALTH_HZ``): no telemetry for
``LINK_LOST_S`` and the link is "lost" (one log line, recorded, sent to the pages); a link
that closes (the vehicle closed the socket, the serial port failed, the brick stopped
answering: loss.LossReporting) is reopened with back-off. The pages get a status message at
``STATUS_HZ`` whatever happens, so a page shows "station lost" on its own timer when they stop.

Access (station/access.py): the server binds 127.0.0.1 unless ``--allow-remote``; every
request must name this server in ``Host``, come from the page's own ``Origin`` and carry the
session's token (the printed URL holds it), except the page's static files.

Shutdown: SIGINT/SIGTERM end ``run_station`` within ``SHUTDOWN_S``: the pages are told
("bye") and closed, the link is closed, the recording finished.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import fields
from importlib import resources
from pathlib import Path

from aiohttp import WSMsgType, web

from geoauv.errors import GeoauvError, InputError
from geoauv.jsontext import finite
from geoauv.sensing.estimator import Estimator
from geoauv.station import access
from geoauv.station import protocol as p
from geoauv.station.log import say
from geoauv.station.maneuvers import TONE_MS, ManeuverMap
from geoauv.station.pages import (
    HEARTBEAT_S,
    KEEPALIVE_S,
    MAX_MESSAGE_BYTES,
    Page,
    limit_connections,
    page_json,
)
from geoauv.station.proportional import (
    WRENCH_AXES,
    WrenchMap,
    load_profile,
    profile_from_dict,
    profile_json,
    profile_toml,
)
from geoauv.station.recording import Recorder
from geoauv.vehicle import Vehicle

STATIC = Path(str(resources.files("geoauv") / "station" / "static"))
LINK_LOST_S = 0.5  # no telemetry for this long: link lost
PAGE_QUIET_S = 0.5  # no command from any page for this long while armed: disarm
HEALTH_HZ = 20.0  # the health timer
STATUS_HZ = 10.0  # status messages to the pages (the station's heartbeat)
BACKOFF_S = (0.25, 0.5, 1.0, 2.0)  # reconnection delays, the last repeated
SILENT_RECONNECT_S = 3.0  # a link open but silent this long is closed and reopened
SHUTDOWN_S = 1.5
LOW_BATTERY_MV = 7200  # NXT: six cells at 1.2 V
BAD_FRAME_EVENT = 128  # the station's own event code in the recording (the vehicle's: 1..4)


class Station:
    """State shared by the link loop, the web page and the recorder."""

    def __init__(self, link, vehicle: Vehicle, maneuvers: ManeuverMap,
                 recorder: Recorder | None = None, estimator: Estimator | None = None,
                 token: str | None = None, served_host: str = "127.0.0.1",
                 profile_path: Path | None = None) -> None:
        """``estimator``: the live orientation from the gyro and the tilt (default: atan2
        tilt, the gyro's bias from its first 100 samples; the commands give the vehicle's 5 s
        whatever the telemetry rate, sensing/onboard.CALIBRATION_S, as the offline flights);
        ``token``: the page's access token (a fresh one when None); ``served_host``: the
        --http host, accepted in ``Host`` headers besides localhost and IP literals;
        ``profile_path``: where the page's mapping screen saves the pad profile."""
        self.link, self.vehicle, self.maneuvers = link, vehicle, maneuvers
        self.recorder, self.token = recorder, token or access.new_token()
        self.served_host = served_host
        self.path = access.session_path(self.token)  # the page's own path (cookie bound)
        self.refused = 0  # requests refused by the access checks
        self.on_telemetry: list[Callable[[], None]] = []  # called after each estimate
        self.estimator = estimator or Estimator()
        self.sockets: set[web.WebSocketResponse] = set()
        self.pages: dict[web.WebSocketResponse, Page] = {}
        self.holder: Page | None = None  # the page that holds command (ARM from it only)
        self._local_page = Page(None, 0)  # handle_page without a page: tests, benchmarks
        self._trusted = None  # connections that showed the token (limit_connections)
        self.invalid = 0  # implausible frames from the vehicle (counted among "bad")
        self.page_refused = 0  # page messages refused
        self.started = time.monotonic()
        self.last_telemetry: float | None = None
        self.state: dict = {"link": "connecting", "orientation": None, "truth": None,
                            "telemetry": None, "round_trip_ms": None, "events": []}
        self.page_times: dict[int, float] | None = None  # sent_ms -> page time, when a
        # benchmark asks for it (set it to {}); off by default: it would grow all session
        self.commands = 0
        self.stopped = False  # STOP pressed (mission fly aborts on it)
        self.armed = False
        self.disarm_reason = "not armed yet"
        self.last_page_command: float | None = None
        self.mission: dict | None = None  # mission fly: plan, segments, progress
        self.replay = hasattr(link, "control")  # a replay link: no commands
        self.profile_path = profile_path
        self.profile = load_profile(profile_path)
        self._wrench: WrenchMap | None = None
        self._arrivals: deque[float] = deque()  # telemetry arrival times of the last second
        self._rtts: deque[float] = deque(maxlen=100)
        self.closing = asyncio.Event()

    def now_ms(self) -> int:
        return int((time.monotonic() - self.started) * 1000) & 0xFFFFFFFF

    def record(self, topic: str, data: dict) -> None:
        """Record ``data`` on ``topic``; a non-finite number is recorded as null (valid JSON)."""
        if self.recorder:
            self.recorder.write(topic, finite(data))

    # -- from the vehicle ------------------------------------------------------------------
    async def pump(self) -> None:
        """Receive messages from the link until cancelled; reopen it when it closes."""
        while True:
            msg = await self.link.receive()
            if isinstance(msg, p.Event) and msg.code == 0 and hasattr(self.link, "reopen"):
                self.set_link("lost", self.link.lost_why or "the link closed")
                await self.reconnect()
                continue
            self.handle_vehicle(msg)

    async def reconnect(self) -> None:
        """Reopen the link with back-off (BACKOFF_S) until it opens; two log lines in all."""
        say("station", f"link {self.link.url}: reconnecting (every "
            f"{BACKOFF_S[0]:g}..{BACKOFF_S[-1]:g} s)")
        attempt = 0
        while True:
            await asyncio.sleep(BACKOFF_S[min(attempt, len(BACKOFF_S) - 1)])
            attempt += 1
            try:
                await self.link.reopen()
            except GeoauvError:
                continue
            say("station", f"link {self.link.url}: reconnected after {attempt} attempt"
                f"{'s' if attempt > 1 else ''}")
            self.last_telemetry = None
            self.state["link"] = "connecting"
            return

    def handle_vehicle(self, msg: p.Message) -> None:
        """A message from the vehicle; an implausible one (protocol.implausible) is counted
        as a bad frame, told to the pages and dropped, and bad telemetry disarms (the
        vehicle's state is unknown)."""
        why = p.implausible(msg)
        if why:
            self._implausible(msg, why)
        elif isinstance(msg, p.Telemetry):
            self._telemetry(msg)
        elif isinstance(msg, p.Truth):
            keys = ("x", "y", "z", "roll", "pitch", "yaw")
            self.state["truth"] = dict(zip(keys, msg.pose, strict=True))
            self.record("/truth", self.state["truth"])
            if self.mission is not None and self.mission.get("flying"):
                self.mission["flown"].append([round(v, 4) for v in msg.pose[:3]])
        elif isinstance(msg, p.Event):
            name = p.EVENT_NAMES.get(msg.code, "link closed by the vehicle")
            event = {"code": msg.code, "name": name, "value": msg.value}
            self.state["events"] = ([event] + self.state["events"])[:20]
            self.record("/event", event)
            self.broadcast({"type": "event", **event})

    def _implausible(self, msg: p.Message, why: str) -> None:
        self.invalid += 1
        if self.invalid == 1 or self.invalid % 100 == 0:
            say("station", f"bad frame from the vehicle dropped: {why} "
                f"({self.invalid} so far)")
        self.record("/event", {"code": BAD_FRAME_EVENT, "name": f"bad frame: {why}",
                               "value": self.invalid})
        self.broadcast({"type": "notice", "text": f"bad frame from the vehicle: {why}"})
        if isinstance(msg, p.Telemetry):
            self.disarm(f"vehicle state unknown ({why})")

    def _telemetry(self, t: p.Telemetry) -> None:
        arrived = time.time()
        self.last_telemetry = time.monotonic()
        self._arrivals.append(self.last_telemetry)
        if self.state["link"] != "up":
            self.set_link("up", "telemetry arriving")
        restarts = self.estimator.restarts
        estimate = self.estimator.update(t, self.last_telemetry)
        if self.estimator.restarts != restarts:
            why = "the vehicle restarted (its clock went back): heading reset to the start's"
            say("station", why)
            self.disarm("the vehicle restarted")
            self.broadcast({"type": "notice", "text": why})
        orientation = {f.name: getattr(estimate, f.name) for f in fields(estimate)}
        rtt = (self.now_ms() - t.echo_ms) % 2**32 if t.echo_ms else None
        rtt = rtt if rtt is not None and rtt < 10000 else None
        if rtt is not None:
            self._rtts.append(rtt)
        tele = {"gyro_deg_s": t.gyro_deg_s, "accel": list(t.accel), "battery_mv": t.battery_mv,
                "vehicle_ms": t.vehicle_ms, "echo_ms": t.echo_ms, "powers": list(t.powers),
                "maneuver": t.maneuver, "watchdog": t.watchdog, "pressure_pa": t.pressure_pa}
        self.state.update(orientation=orientation, telemetry=tele, round_trip_ms=rtt)
        self.record("/telemetry", tele)
        self.record("/orientation", orientation)
        for listener in self.on_telemetry:
            listener()
        self.broadcast({"type": "telemetry", "arrived": arrived * 1000.0,
                        **self.snapshot(full=False)}, telemetry=True)

    # -- health ----------------------------------------------------------------------------
    def set_link(self, state: str, why: str) -> None:
        """A link state change: one log line, recorded, told to the pages; loss disarms."""
        if state == self.state["link"]:
            return
        self.state["link"] = state
        say("station", f"link {self.link.url}: {state} ({why})")
        self.record("/link", {"state": state, **self.quality()})
        if state == "lost":
            self.disarm("link lost")
        self.broadcast({"type": "status", **self.snapshot()})

    def quality(self) -> dict:
        """Link quality: telemetry rate (Hz, last second), frames, bad, lost, round trip."""
        d = self.link.decoder
        arrivals, since = self._arrivals, time.monotonic() - 1.0
        while arrivals and arrivals[0] < since:
            arrivals.popleft()
        rate = len(arrivals)
        rtts = sorted(self._rtts)
        return {"rate_hz": rate, "frames": d.frames, "bad": d.bad + self.invalid,
                "implausible": self.invalid, "lost": d.lost,
                "round_trip_ms": self.state["round_trip_ms"],
                "round_trip_p95_ms": rtts[int(0.95 * (len(rtts) - 1))] if rtts else None}

    def check_health(self) -> None:
        """The timer's work: link lost on silence, disarm on a quiet page."""
        now = time.monotonic()
        silent = (now - self.last_telemetry if self.last_telemetry is not None
                  else now - self.started)
        replay_idle = self.replay and not (self.link.playing and not self.link.finished.is_set())
        if self.state["link"] == "up" and silent > LINK_LOST_S and not replay_idle:
            self.set_link("lost", f"no telemetry for {LINK_LOST_S:g} s")
        if (self.armed and self.mission is None and self.last_page_command is not None
                and now - self.last_page_command > PAGE_QUIET_S):
            self.disarm("no commands from the page")

    async def health(self) -> None:
        """Run check_health at HEALTH_HZ and send status at STATUS_HZ, until cancelled;
        reopen a link that stays silent though open."""
        every = max(1, round(HEALTH_HZ / STATUS_HZ))
        tick = 0
        while True:
            await asyncio.sleep(1.0 / HEALTH_HZ)
            self.check_health()
            tick += 1
            if tick % every == 0:
                self.broadcast({"type": "status", **self.snapshot()})
            silent = time.monotonic() - (self.last_telemetry or self.started)
            if (hasattr(self.link, "reopen") and self.state["link"] == "lost"
                    and silent > SILENT_RECONNECT_S and not self.replay):
                self.last_telemetry = time.monotonic()  # once per SILENT_RECONNECT_S
                with contextlib.suppress(GeoauvError):
                    await self.link.reopen()

    # -- arming ----------------------------------------------------------------------------
    def _holds_command(self, page: Page) -> bool:
        """Whether ``page`` holds command: it does, or no page holds it (the holder closed or
        has sent no command for PAGE_QUIET_S), and then it takes it."""
        holder, now = self.holder, time.monotonic()
        if holder is page:
            return True
        if (holder is None or (holder.ws is not None and holder.ws.closed)
                or holder.last_command is None or now - holder.last_command > PAGE_QUIET_S):
            self.holder = page
            if self.sockets:
                say("station", f"page {page.number} holds command")
            return True
        return False

    def _cannot_arm(self) -> str | None:
        if self.replay:
            return "a replay takes no commands"
        if self.state["link"] != "up":
            return f"the link is {self.state['link']}"
        return None

    def arm_page(self, page: Page, by: str) -> str | None:
        """ARM from a page: only from the page holding command, only while its input is
        neutral (as ArduSub arms on neutral throttle); the reason it cannot be, or None."""
        why = self._cannot_arm()
        if why:
            return why
        if page.last_command is None:
            return "no input from this page yet (connect a pad or press a mapped key)"
        if not self._holds_command(page):
            return f"page {self.holder.number} holds command"
        if not page.neutral:
            return "the inputs are not neutral: release every button and stick first"
        if time.monotonic() - (page.last_command or -1e9) > PAGE_QUIET_S:
            return "no input from this page for 0.5 s"
        return self.arm(by)

    def arm(self, by: str) -> str | None:
        """Arm (mission fly; a page through ``arm_page``); the reason it cannot be, or None."""
        why = self._cannot_arm()
        if why:
            return why
        if not self.armed:
            self.armed, self.stopped, self.disarm_reason = True, False, ""
            say("station", f"armed ({by})")
            self.record("/command", {"kind": "arm", "name": by, "sent_ms": self.now_ms()})
        return None

    def disarm(self, reason: str) -> None:
        if self.armed:
            say("station", f"disarmed: {reason}")
            self.record("/command", {"kind": "disarm", "name": reason,
                                     "sent_ms": self.now_ms()})
        self.armed, self.disarm_reason = False, reason

    # -- snapshot for the page ---------------------------------------------------------------
    def snapshot(self, full: bool = True) -> dict:
        """What the page shows; ``full`` adds the mission's progress and flown path, the
        replay's position and the last events (status messages, 10 Hz; the 100 Hz telemetry
        messages leave them out: events also come as messages of their own)."""
        link = {"state": self.state["link"], "url": self.link.url, **self.quality()}
        out = {"orientation": self.state["orientation"], "truth": self.state["truth"],
               "telemetry": self.state["telemetry"], "link": link, "commands": self.commands,
               "armed": self.armed, "disarm_reason": self.disarm_reason,
               "station_ms": self.now_ms(), "pages": len(self.pages)}
        if full:
            out.update(mission=self.mission_view(), replay=self._replay_view(),
                       events=self.state["events"])
        return out

    def mission_view(self) -> dict | None:
        """The mission the page shows (None without one): name, state, elapsed and left (s),
        segment, the flown path."""
        m = self.mission
        if m is None:
            return None
        view = {k: m[k] for k in ("name", "duration_s", "controller", "flying", "state")}
        elapsed = time.monotonic() - m["started"] if m.get("started") else 0.0
        elapsed = min(elapsed, m["duration_s"])
        segment = next((s for s in m["segments"] if elapsed < s["end_s"]), m["segments"][-1])
        view.update(elapsed_s=round(elapsed, 2), time_left_s=round(m["duration_s"] - elapsed, 2),
                    segment=segment["name"], flown=m["flown"][-2000::5])
        return view

    def _replay_view(self) -> dict | None:
        return self.link.position() if self.replay else None

    # -- from the page ---------------------------------------------------------------------
    async def handle_text(self, text: str, page: Page | None = None) -> dict | None:
        """A message from ``page``, and the reply for it if any; a malformed one (not JSON,
        nested too deep, too long, a wrong field) is refused with one logged line and a
        notice to the page, which stays open (only a page that showed the token gets here)."""
        data = parse_page(text, len(self.maneuvers.maneuvers))
        if isinstance(data, str):
            self.page_refused += 1
            say("station", f"page message refused: {data}: {text[:80]!r}")
            return {"type": "notice", "text": f"message refused: {data}"[:200]}
        return await self.handle_page(data, page)

    async def handle_page(self, data: dict, page: Page | None = None) -> dict | None:
        """A checked page message (``parse_page``) from ``page`` (None: the one local page);
        the reply for the page, if any. Commands from a page that does not hold command are
        not forwarded; STOP from any page is."""
        page = page or self._local_page
        kind = data["type"]
        sent = self.now_ms()
        if kind in ("command", "wrench"):
            page.last_command = time.monotonic()
            page.neutral = (data.get("maneuver") is None if kind == "command"
                            else not any(data["axes"].values()))
            if not self._holds_command(page):
                return None
            self.last_page_command = page.last_command
            if self.page_times is not None and isinstance(data.get("t_page"), int | float):
                self.page_times[sent] = float(data["t_page"])
            if not self.armed or self.mission is not None:
                await self.link.send(p.Heartbeat(sent))  # disarmed: motors off, link alive
            elif kind == "command":
                await self._maneuver(data.get("maneuver"), sent)
            else:
                await self._proportional(data["axes"], sent)
            self.commands += 1
        elif kind == "stop":
            if not self._send_now(p.Stop(sent)):  # at once, no wait for the loop's writer
                await self.link.send(p.Stop(sent))
            self.stopped = True
            self.disarm(f"STOP ({data.get('by', 'page')})")
            self.record("/command", {"kind": "stop", "sent_ms": sent})
        elif kind == "arm":
            why = self.arm_page(page, data.get("by", "page"))
            return {"type": "notice", "text": f"cannot arm: {why}"} if why else None
        elif kind == "disarm":
            self.disarm(str(data.get("reason", "page")))
        elif kind == "tone":
            await self.link.send(p.Tone(int(data["hz"]), TONE_MS, sent))
            self.record("/command", {"kind": "tone", "tone_hz": data["hz"], "sent_ms": sent})
        elif kind == "profile":
            return self.save_profile(data["profile"])
        elif kind == "replay" and self.replay:
            self.link.control(data)
            self.estimator.restart_clock()
            self.broadcast({"type": "status", **self.snapshot()})
        return None

    async def _maneuver(self, index: int | None, sent: int) -> None:
        valid = index is not None
        index = index if valid else p.NO_MANEUVER
        await self.link.send(p.Maneuver(index, sent))
        name = self.maneuvers.maneuvers[index].name if valid else "neutral"
        self.record("/command", {"kind": "maneuver", "maneuver": index, "name": name,
                                 "sent_ms": sent})

    async def _proportional(self, axes: dict[str, float], sent: int) -> None:
        if self._wrench is None:
            self._wrench = WrenchMap(self.vehicle)
        powers = self._wrench.powers(axes)
        await self.link.send(p.Powers(p.padded(powers), sent))
        self.record("/command", {"kind": "powers", "powers": list(powers), "sent_ms": sent})

    def save_profile(self, data: dict) -> dict:
        """The mapping screen's profile, checked, saved as TOML to ``profile_path``."""
        try:
            profile = profile_from_dict(data, "page profile")
        except InputError as exc:
            return {"type": "notice", "text": str(exc)}
        if self.profile_path is None:
            return {"type": "notice", "text": "no --pad-profile file given: not saved"}
        self.profile = profile
        target = Path(self.profile_path)
        staged = target.with_name(f".{target.name}.partial")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            staged.write_text(profile_toml(profile), encoding="utf-8")
            staged.replace(target)
        except OSError as exc:
            return {"type": "notice", "text": f"cannot save {target}: {exc.strerror}"}
        say("station", f"pad profile saved to {target}")
        return {"type": "notice", "text": f"profile saved to {target}"}

    async def send_powers(self, powers: tuple[int, ...]) -> None:
        """Per-motor powers to the vehicle (mission fly) while armed, recorded; a heartbeat
        when disarmed."""
        sent = self.now_ms()
        if not self.armed:
            await self.link.send(p.Heartbeat(sent))
            return
        await self.link.send(p.Powers(p.padded(powers), sent))
        self.record("/command", {"kind": "powers", "powers": list(powers), "sent_ms": sent})

    def send_powers_now(self, powers: tuple[int, ...],
                        loop: asyncio.AbstractEventLoop) -> bool:
        """``send_powers`` from another thread (mission fly's command thread), written to the
        link without the event loop where the link can (``send_now``), recorded on ``loop``;
        False when the link cannot: then send it with ``send_powers`` on the loop."""
        sent = self.now_ms()
        armed = self.armed
        msg = (p.Powers(p.padded(powers), sent) if armed
               else p.Heartbeat(sent))
        if not self._send_now(msg):
            return False
        if armed:
            loop.call_soon_threadsafe(self.record, "/command", {
                "kind": "powers", "powers": list(powers), "sent_ms": sent})
        return True

    def _send_now(self, msg: p.Message) -> bool:
        """``msg`` written to the link at once where it can (links.LossReporting.send_now)."""
        send_now = getattr(self.link, "send_now", None)
        return bool(send_now and send_now(msg))

    def broadcast(self, message: dict, telemetry: bool = False) -> None:
        """Queue ``message`` for every page (pages.Page: bounded; old telemetry dropped)."""
        if not self.pages:
            return
        text = page_json(message)
        for page in self.pages.values():
            page.put(text, telemetry)

    # -- mission fly (station/fly.py's hook) ---------------------------------------------------
    def show_mission(self, name: str, segments: list[tuple[str, float]], plan_path: list,
                     controller: str) -> None:
        """A mission to show on the page: segment (name, duration s) list, planned path
        (m, NED), the controller's description. ``mission_started`` starts its clock."""
        ends, total = [], 0.0
        for seg_name, duration in segments:
            total += duration
            ends.append({"name": seg_name, "end_s": total})
        self.mission = {"name": name, "segments": ends, "duration_s": total,
                        "plan": plan_path, "controller": controller, "flying": False,
                        "state": "calibrating the gyro", "started": None, "flown": []}

    def mission_state(self, text: str) -> None:
        """What the mission is doing now (shown on the page)."""
        if self.mission is not None:
            self.mission["state"] = text

    def mission_started(self, at: float | None = None) -> None:
        """fly.py's hook: the flight's clock starts now (time.monotonic())."""
        if self.mission is not None:
            self.mission.update(started=at or time.monotonic(), flying=True, state="flying")

    def mission_finished(self) -> None:
        if self.mission is not None:
            self.mission.update(flying=False,
                                state="aborted (STOP)" if self.stopped else "finished")

    # -- the web application ---------------------------------------------------------------
    def config(self) -> dict:
        names = [t.name for t in self.vehicle.thrusters]
        return {"vehicle": {"name": self.vehicle.name, "dimensions_m": self.vehicle.dimensions,
                            "thrusters": names, "labels": [readable(n) for n in names]},
                "map": self.maneuvers.as_json(), "link": self.link.url,
                "mode": "replay" if self.replay else ("mission" if self.mission else "pilot"),
                "profile": profile_json(self.profile), "axes": list(WRENCH_AXES),
                "plan": self.mission["plan"] if self.mission else None,
                "low_battery_mv": LOW_BATTERY_MV, "link_lost_s": LINK_LOST_S}

    def app(self) -> web.Application:
        """The page at ``/`` and at its own path (``access.session_path``: where the cookie is
        bound), its API, WebSocket and static files under both."""
        app = web.Application(middlewares=[self._guard])
        for base in ("/", self.path):
            app.router.add_get(base, self._index)
            app.router.add_get(base + "api/config", self._config)
            app.router.add_get(base + "api/state", self._state)
            app.router.add_get(base + "ws", self._websocket)
            app.router.add_static(base + "static", STATIC)
        return app

    @web.middleware
    async def _guard(self, request: web.Request, handler):
        why = access.refusal(request, self.token, self.served_host)
        if not why and self._trusted is not None and request.protocol is not None:
            self._trusted.add(request.protocol)  # outside the per-client connection cap
        if why:
            self.refused += 1
            if self.refused == 1 or self.refused % 100 == 0:
                say("station", f"refused {request.method} {request.path} ({why}; "
                    f"{self.refused} refused so far)")
            return web.Response(status=403, text=f"geoauv station: {why}: open the URL the "
                                "station printed (it carries the session's token)")
        response = await handler(request)
        if request.query.get("token") and request.path == self.path:
            response.set_cookie(access.COOKIE, self.token, path=self.path, httponly=True,
                                samesite="Strict")
        return response

    async def _config(self, request: web.Request) -> web.Response:
        return web.json_response(self.config())

    async def _state(self, request: web.Request) -> web.Response:
        return web.json_response(self.snapshot())

    async def _index(self, request: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC / "index.html")

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        """One page: its messages in, its bounded queue out (pages.Page), pinged every
        HEARTBEAT_S; messages longer than MAX_MESSAGE_BYTES close it (aiohttp)."""
        ws = web.WebSocketResponse(heartbeat=HEARTBEAT_S, max_msg_size=MAX_MESSAGE_BYTES)
        await ws.prepare(request)
        if self.closing.is_set():
            await ws.close()
            return ws
        self._pages_opened = getattr(self, "_pages_opened", 0) + 1
        page = Page(ws, self._pages_opened)
        self.sockets.add(ws)
        self.pages[ws] = page
        page.put(page_json({"type": "hello", **self.config()}))
        sender = asyncio.create_task(page.run())
        transport = request.transport
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    reply = await self.handle_text(msg.data, page)
                    if reply:
                        page.put(page_json(reply))
        finally:
            sender.cancel()
            if transport is not None and transport.get_write_buffer_size():
                transport.abort()  # a page that stopped reading: its buffer freed now
            self.sockets.discard(ws)
            self.pages.pop(ws, None)
            if self.holder is page:
                self.holder = None
                if self.mission is None:
                    self.disarm("the page holding command closed")
            if not self.sockets and self.mission is None:
                self.disarm("no page open")
        return ws

    async def close_pages(self) -> None:
        """Tell every page the station is going, and close them (SHUTDOWN_S at most)."""
        self.closing.set()
        text = json.dumps({"type": "bye", "text": "the station has stopped"})
        sockets = [ws for ws in self.sockets if not ws.closed]
        with contextlib.suppress(Exception):
            await asyncio.wait_for(asyncio.gather(*(_send(ws, text) for ws in sockets)), 0.3)
        with contextlib.suppress(Exception):
            await asyncio.wait_for(asyncio.gather(*(ws.close() for ws in sockets),
                                                  return_exceptions=True), 0.5)


async def _send(ws: web.WebSocketResponse, text: str) -> None:
    with contextlib.suppress(ConnectionError, RuntimeError):
        await ws.send_str(text)


def readable(name: str) -> str:
    """``vertical_front_starboard`` -> ``vertical front starboard``."""
    return name.replace("_", " ")


async def until_signalled() -> None:
    """Return on SIGINT or SIGTERM (the handlers are this loop's while it waits)."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    installed = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
            installed.append(sig)
    try:
        await stop.wait()
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)


async def run_station(station: Station, host: str, port: int,
                      ready: Callable[[str], None] | None = None,
                      until: asyncio.Future | None = None, signals: bool = False) -> None:
    """Open the link, serve the page and pump telemetry until cancelled, ``until`` is done or
    (``signals``) SIGINT/SIGTERM arrives; then close everything within SHUTDOWN_S."""
    await station.link.open()  # a link that cannot open raises one clear InputError here
    runner = web.AppRunner(station.app(), shutdown_timeout=0.5, keepalive_timeout=KEEPALIVE_S)
    await runner.setup()
    station._trusted = limit_connections(runner.server)
    site = web.TCPSite(runner, host, port)
    try:
        await site.start()
    except OSError as exc:
        await station.link.close()
        await runner.cleanup()
        raise InputError(f"cannot serve the page: {exc.strerror or exc}", field="http",
                         value=f"{host}:{port}") from None
    bound = runner.addresses[0][1]
    shown = "127.0.0.1" if host in access.LOCAL_NAMES else host
    url = f"http://{shown}:{bound}{station.path}?token={station.token}"
    if ready:
        ready(url)
    tasks = [asyncio.create_task(station.pump()), asyncio.create_task(station.health())]
    waits = [asyncio.ensure_future(until if until is not None else asyncio.Event().wait())]
    if signals:
        waits.append(asyncio.ensure_future(until_signalled()))
    try:
        done, _ = await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            if not task.cancelled() and task.exception():
                raise task.exception()
    finally:
        for task in tasks + waits:
            task.cancel()
        with contextlib.suppress(Exception):  # motors off as the station goes
            await asyncio.wait_for(station.link.send(p.Stop(station.now_ms())), 0.3)
        await station.close_pages()
        with contextlib.suppress(Exception):
            await asyncio.wait_for(station.link.close(), 0.5)
        with contextlib.suppress(Exception):
            await asyncio.wait_for(runner.cleanup(), SHUTDOWN_S)
        if station.recorder:
            station.recorder.close()


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number")


def _number(value: object, low: float, high: float) -> bool:
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value) and low <= value <= high)


MAX_PAGE_TEXT = 16384  # characters in one page message (a pad profile is about 1000)
MAX_PAGE_DEPTH = 4  # arrays and objects nested in a page message (a profile: 3)


def _nesting(text: str) -> int:
    """The deepest nesting of JSON arrays and objects in ``text``, strings skipped (an
    upper bound for text that is not JSON)."""
    depth = deepest = 0
    quoted = escaped = False
    for ch in text:
        if quoted:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                quoted = False
        elif ch == '"':
            quoted = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def parse_page(text: str, maneuvers: int) -> dict | str:
    """A page message checked field by field, or the reason it is refused.

    ``{"type": "command", "maneuver": k|null}`` (k < ``maneuvers``; null: neutral),
    ``{"type": "wrench", "axes": {surge|heave|roll|pitch|yaw: -1..1}}``, ``stop``, ``arm``,
    ``disarm``, ``{"type": "tone", "hz": 20..20000}``, ``{"type": "profile", "profile": {}}``,
    ``{"type": "replay", "action": "play"|"pause"|"seek"|"speed", "t": s, "speed": x}``."""
    if len(text) > MAX_PAGE_TEXT:
        return f"{len(text)} characters: expected at most {MAX_PAGE_TEXT}"
    depth = _nesting(text)
    if depth > MAX_PAGE_DEPTH:
        return f"nested {depth} deep: expected at most {MAX_PAGE_DEPTH}"
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:
        return f"not JSON ({exc})"
    if not isinstance(data, dict):
        return f"expected a JSON object, got {type(data).__name__}"
    kind = data.get("type")
    if kind == "command":
        index = data.get("maneuver")
        if index is not None and not (isinstance(index, int) and not isinstance(index, bool)
                                      and 0 <= index < maneuvers):
            return f"maneuver = {index!r}: expected null or an index 0..{maneuvers - 1}"
    elif kind == "wrench":
        axes = data.get("axes")
        if not (isinstance(axes, dict) and set(axes) <= set(WRENCH_AXES)
                and all(_number(v, -1.0, 1.0) for v in axes.values())):
            return f"axes = {axes!r}: expected {{{', '.join(WRENCH_AXES)}: -1..1}}"
    elif kind == "tone":
        if not _number(data.get("hz"), 20, 20000):
            return f"hz = {data.get('hz')!r}: expected a frequency 20..20000"
    elif kind == "profile":
        if not isinstance(data.get("profile"), dict):
            return "profile: expected a table of axes"
    elif kind == "replay":
        action = data.get("action")
        if action not in ("play", "pause", "seek", "speed"):
            return f"action = {action!r}: expected play, pause, seek or speed"
        if action == "seek" and not _number(data.get("t"), 0.0, 1e9):
            return f"t = {data.get('t')!r}: expected seconds >= 0"
        if action == "speed" and not _number(data.get("speed"), 0.05, 100.0):
            return f"speed = {data.get('speed')!r}: expected 0.05..100"
    elif kind not in ("stop", "arm", "disarm"):
        return f"type = {kind!r}: expected command, wrench, stop, arm, disarm, tone, " \
               "profile or replay"
    for key in ("by", "reason"):
        if key in data and not (isinstance(data[key], str) and len(data[key]) <= 60):
            return f"{key} = {data[key]!r}: expected a short text"
    return data
