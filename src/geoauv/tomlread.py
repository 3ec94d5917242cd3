"""Typed reading of TOML tables with one clear error per mistake (file, field, value, expected)."""

from __future__ import annotations

from pathlib import Path

from geoauv.errors import GeoauvError, VehicleFileError, escaped
from geoauv.ranges import Range
from geoauv.readers import read_toml

__all__ = ["Reader", "read_toml", "open_data_file", "resolve", "shipped_names", "FIELD_LIMIT"]


class Reader:
    """Reads typed fields from a TOML table, raising one clear error per mistake."""

    def __init__(self, data: dict, file: str, prefix: str = "",
                 error: type[GeoauvError] = VehicleFileError) -> None:
        self.data, self.file, self.prefix, self.error = data, file, prefix, error
        self.used: set[str] = set()

    def fail(self, key: str, value: object, expected: str) -> GeoauvError:
        """The error for field ``key`` holding ``value`` where ``expected`` was wanted."""
        return self.error(f"field '{self.prefix}{key}' = {value!r}: expected {expected}",
                          source=self.file)

    def get(self, key: str, default: object = ...) -> object:
        """The raw value of ``key`` (``default`` if absent; required when no default)."""
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self.error(f"missing field '{self.prefix}{key}'", source=self.file)
            return default
        return self.data[key]

    def has(self, key: str) -> bool:
        return key in self.data

    def text(self, key: str, default: object = ...) -> str:
        value = self.get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, value, "a string")
        plain = value.replace("\n", " ").replace("\t", " ")
        if escaped(plain) != plain:  # escape codes would act on the terminal that shows it
            raise self.fail(key, value, "text without control characters (escape codes)")
        return value

    def flag(self, key: str, default: object = ...) -> bool:
        value = self.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, value, "true or false")
        return value

    def number(self, key: str, unit: str, positive: bool = False, nonneg: bool = False,
               default: object = ..., rng: Range | None = None) -> float:
        """A finite number in ``unit`` inside ``rng`` (or positive / >= 0 / any, at most
        :data:`FIELD_LIMIT` in size); ``default`` (returned as is, e.g. None) when absent."""
        if default is not ... and key not in self.data:
            self.used.add(key)
            return default  # type: ignore[return-value]
        value = self.get(key)
        rng = rng or _range(unit, positive, nonneg)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, value, f"a number ({rng.unit})")
        if not rng.ok(value):
            raise self.fail(key, value, rng.expected())
        return float(value)

    def vector(self, key: str, size: int | None, unit: str, positive: bool = False,
               nonneg: bool = False, rng: Range | None = None) -> tuple[float, ...]:
        """A list of ``size`` (any number when None) finite numbers inside ``rng``."""
        value = self.get(key)
        rng = rng or _range(unit, positive, nonneg)
        expected = f"a list of {size or 'some'} numbers ({rng.unit})"
        ok = isinstance(value, list) and (size is None or len(value) == size)
        if not ok or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value):
            raise self.fail(key, value, expected)
        if not rng.all_ok(value):
            raise self.fail(key, value, rng.expected(size or len(value)))
        return tuple(float(v) for v in value)

    def table(self, key: str) -> Reader:
        value = self.get(key)
        if not isinstance(value, dict):
            raise self.fail(key, value, "a table")
        return Reader(value, self.file, f"{self.prefix}{key}.", self.error)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            allowed = ", ".join(sorted(self.used))
            raise self.error(f"unknown field '{self.prefix}{unknown[0]}': expected one of "
                             f"{allowed}", source=self.file)


# The size bound of a field whose reader gives no range of its own: beyond any physical value
# geoauv reads (1e9 N, kg, m, s, ...), so that 1e300 or 1e12 is refused, not computed with.
FIELD_LIMIT = 1e9


def _range(unit: str, positive: bool, nonneg: bool) -> Range:
    """[0 <] x <= FIELD_LIMIT, or |x| <= FIELD_LIMIT, in ``unit``."""
    if positive:
        return Range(unit, 0.0, FIELD_LIMIT, open_low=True)
    if nonneg:
        return Range(unit, 0.0, FIELD_LIMIT)
    return Range(unit, -FIELD_LIMIT, FIELD_LIMIT)


def shipped_names(folder: str) -> list[str]:
    """Names of the TOML files shipped in the package folder ``folder`` (e.g. "vehicles")."""
    from importlib import resources

    root = resources.files("geoauv") / folder
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def resolve(name_or_path: str | Path, folder: str, kind: str,
            error: type[GeoauvError]) -> Path:
    """The file behind a shipped name or a path; an unknown name lists the shipped ones."""
    from importlib import resources

    candidate = Path(name_or_path)
    names = shipped_names(folder)
    if candidate.suffix == ".toml" or candidate.is_file():
        if not candidate.is_file():
            raise error(f"no such {kind} file", source=str(candidate))
        return candidate
    if str(name_or_path) in names:  # a shipped name wins over a folder of the same name
        return Path(str(resources.files("geoauv") / folder / f"{name_or_path}.toml"))
    if candidate.exists():
        raise error(f"is a folder: expected a {kind} file", source=str(candidate))
    raise error(f"unknown {kind} '{name_or_path}': expected a file or one of {', '.join(names)}")


def open_data_file(path: Path, kind: str) -> Reader:
    """A Reader on an identification file (component, drag-tow, decay, project)."""
    from geoauv.errors import DataFileError

    if path.is_dir():
        raise DataFileError(f"is a folder: expected a {kind} file", source=str(path))
    if not path.is_file():
        raise DataFileError(f"no such {kind} file", source=str(path))
    return Reader(read_toml(path, DataFileError, f"{kind} file"), str(path),
                  error=DataFileError)
