"""The maneuver map of thesis Table 6: pad buttons -> motor powers or a tone.

Loaded from ``station/maneuvers.toml`` (or a user's copy); validated against the vehicle's
thruster names. The same map runs in the page (button combinations -> maneuver index) and in
the vehicle (index -> motor powers): ``Maneuver.powers_for(vehicle)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from geoauv.errors import InputError
from geoauv.tomlread import Reader, read_toml
from geoauv.vehicle import Vehicle

TONE_MS = 300  # duration of a played note (ms)


@dataclass(frozen=True)
class ManeuverSpec:
    name: str
    thesis: str
    buttons: tuple[str, ...]
    powers: dict[str, int]
    tone_hz: float | None

    def powers_for(self, vehicle: Vehicle) -> tuple[int, ...]:
        """Motor powers in the vehicle's thruster order (0 for thrusters not named)."""
        return tuple(int(self.powers.get(t.name, 0)) for t in vehicle.thrusters)


@dataclass(frozen=True)
class ManeuverMap:
    path: str
    buttons: dict[str, int]
    keys: dict[str, str]
    maneuvers: tuple[ManeuverSpec, ...]

    def resolve(self, held: set[str]) -> int | None:
        """Index of the maneuver for the held pad names: all its buttons held, most buttons."""
        best, size = None, 0
        for k, m in enumerate(self.maneuvers):
            if set(m.buttons) <= held and len(m.buttons) > size:
                best, size = k, len(m.buttons)
        return best

    def as_json(self) -> dict:
        """What the page needs: layout, keys and each maneuver's buttons and description."""
        return {"buttons": self.buttons, "keys": self.keys,
                "maneuvers": [{"name": m.name, "buttons": list(m.buttons),
                               "tone_hz": m.tone_hz, "powers": m.powers}
                              for m in self.maneuvers]}


def default_map_path(vehicle: Vehicle | None = None) -> Path:
    """The shipped map: ``maneuvers-<vehicle name>.toml`` where there is one (the BlueROV2
    Heavy's), else thesis Table 6's ``maneuvers.toml`` (the LAUV's)."""
    folder = Path(str(resources.files("geoauv") / "station"))
    own = folder / f"maneuvers-{vehicle.name}.toml" if vehicle else None
    return own if own is not None and own.is_file() else folder / "maneuvers.toml"


def load_map(path: str | Path | None = None, vehicle: Vehicle | None = None) -> ManeuverMap:
    """Read and check a maneuver map (the vehicle's shipped one when ``path`` is None);
    thruster names are checked against ``vehicle``."""
    path = Path(path) if path else default_map_path(vehicle)
    if not path.is_file():
        raise InputError(f"{path}: no such maneuver map file")
    top = Reader(read_toml(path, InputError), str(path), error=InputError)
    buttons_t, keys_t = top.table("buttons"), top.table("keys")
    buttons = {}
    for name in list(buttons_t.data):
        value = buttons_t.get(name)
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 32:
            raise buttons_t.fail(name, value, "a button index 0..31 (W3C standard layout)")
        buttons[name] = value
    keys = {name: keys_t.text(name) for name in list(keys_t.data)}
    entries = top.get("maneuver")
    if not isinstance(entries, list) or not entries:
        raise top.fail("maneuver", entries, "one or more [[maneuver]] tables")
    names = {t.name for t in vehicle.thrusters} if vehicle else None
    maneuvers = tuple(_maneuver(Reader(e, str(path), f"maneuver[{k}].", InputError), buttons,
                                names) for k, e in enumerate(entries))
    top.finish()
    if len(maneuvers) >= 255:
        raise InputError(f"{path}: {len(maneuvers)} maneuvers: expected at most 254")
    return ManeuverMap(str(path), buttons, keys, maneuvers)


def _maneuver(m: Reader, buttons: dict[str, int], thrusters: set[str] | None) -> ManeuverSpec:
    pressed = m.get("buttons")
    if not isinstance(pressed, list) or not pressed or any(b not in buttons for b in pressed):
        raise m.fail("buttons", pressed, "a list of names from [buttons]: "
                     + ", ".join(buttons))
    powers = m.get("powers", {})
    if not isinstance(powers, dict):
        raise m.fail("powers", powers, "a table thruster name = NXT power")
    for name, value in powers.items():
        if thrusters is not None and name not in thrusters:
            raise m.fail(f"powers.{name}", value, "a thruster of the vehicle: "
                         + ", ".join(sorted(thrusters)))
        if isinstance(value, bool) or not isinstance(value, int) or not -100 <= value <= 100:
            raise m.fail(f"powers.{name}", value, "an NXT power -100..100")
    tone = m.number("tone_hz", "Hz", positive=True, default=None)
    spec = ManeuverSpec(name=m.text("name"), thesis=m.text("thesis", ""),
                        buttons=tuple(pressed), powers=dict(powers), tone_hz=tone)
    m.finish()
    return spec
