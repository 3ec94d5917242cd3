"""What a vehicle does with the station's commands (docs/protocol.md), shared by the virtual
LAUV and the NXT direct link: maneuvers of the map, per-motor powers, tones, stop, and the
0.5 s watchdog that stops every motor when commands stop coming.

Subclasses say how powers reach the motors (``_apply``), how a tone is played (``_play``),
how an event is reported (``_event``) and what time it is (``_now``, seconds).
"""

from __future__ import annotations

from geoauv.station import protocol as p
from geoauv.station.maneuvers import TONE_MS, ManeuverMap
from geoauv.vehicle import Vehicle

WATCHDOG_S = 0.5
EVENT_WATCHDOG, EVENT_TONE, EVENT_RESUMED = 1, 2, 3


class CommandExecutor:
    def __init__(self, vehicle: Vehicle, maneuvers: ManeuverMap) -> None:
        self.vehicle, self.maneuvers = vehicle, maneuvers
        self.powers = (0,) * len(vehicle.thrusters)
        self.maneuver = p.NO_MANEUVER
        self.last_command: float | None = None  # _now() of the last valid command
        self.echo_ms = 0
        self.watchdog = False

    def handle(self, msg: p.Message) -> None:
        """A valid command from the station; vehicle-to-station messages are ignored."""
        if isinstance(msg, p.Telemetry | p.Event | p.Truth):
            return
        if self.watchdog:
            self.watchdog = False
            self._event(EVENT_RESUMED, 0)
        self.last_command = self._now()
        self.echo_ms = msg.sent_ms
        if isinstance(msg, p.Maneuver):
            self._run_maneuver(msg.index)
        elif isinstance(msg, p.Powers):
            self.maneuver = p.NO_MANEUVER
            self._set(tuple(max(-100, min(100, v)) for v in msg.powers[:len(self.powers)]))
        elif isinstance(msg, p.Tone):
            self._tone(msg.frequency_hz, msg.duration_ms)
        elif isinstance(msg, p.Stop):
            self._neutral()

    def check_watchdog(self) -> None:
        """Stop every motor (and say so) when no command came for WATCHDOG_S."""
        idle = self._now() - self.last_command if self.last_command is not None else 0.0
        if idle > WATCHDOG_S and not self.watchdog:
            self.watchdog = True
            self._neutral()
            self._event(EVENT_WATCHDOG, 0)

    def _run_maneuver(self, index: int) -> None:
        if index >= len(self.maneuvers.maneuvers):  # NO_MANEUVER included
            self._neutral()
            return
        spec = self.maneuvers.maneuvers[index]
        if spec.tone_hz and self.maneuver != index:
            self._tone(round(spec.tone_hz), TONE_MS)
        self.maneuver = index
        self._set(spec.powers_for(self.vehicle))

    def _neutral(self) -> None:
        self.maneuver = p.NO_MANEUVER
        self._set((0,) * len(self.powers))

    def _set(self, powers: tuple[int, ...]) -> None:
        self.powers = powers
        self._apply(powers)

    def _tone(self, frequency: int, duration_ms: int) -> None:
        self._play(frequency, duration_ms)
        self._event(EVENT_TONE, frequency)

    def _apply(self, powers: tuple[int, ...]) -> None:
        raise NotImplementedError

    def _play(self, frequency: int, duration_ms: int) -> None:
        raise NotImplementedError

    def _event(self, code: int, value: int) -> None:
        raise NotImplementedError

    def _now(self) -> float:
        raise NotImplementedError
