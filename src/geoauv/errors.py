"""Error types for user mistakes. The CLI turns each into one line and exit code 2.

Every line names where the mistake is (the file or the option), the field, the value and what
was expected. An error raised deep in the library often knows the field, the value and the
expectation but not where they came from (``failed thrusters = [1, ..., 6]: ...`` does not know
it was ``--failed-thrusters``); the caller that does know wraps the call in
:func:`attributed` and the error's ``source`` is filled in::

    with attributed("--failed-thrusters"):
        vehicle.without_thrusters(failed)
    # geoauv: error: --failed-thrusters: failed thrusters = [1, 2, 3, 4, 5, 6]: ...

An error that already names its source (a file reader passes ``source=file``) keeps it.

A library function that checks one of its own parameters names it and its value, never a
command-line option: ``InputError("cannot connect: refused", field="link", value=url)`` reads
``link = 'tcp://...': cannot connect: refused`` from Python, and the CLI, which knows that the
parameter came from ``--link``, prints ``--link tcp://...: cannot connect: refused``
(:func:`geoauv.cli.main` maps a field to the option whose ``dest`` it is). Other parameters a
message names are its ``mentions``, written as their field names (``dask.ca``); the CLI shows
each as its option too (:meth:`GeoauvError.shown`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Mapping
from contextlib import contextmanager

# Characters that would act on a terminal or a log instead of being shown: C0 and C1 controls
# (escape codes, newlines, carriage returns), DEL, line separators and bidirectional overrides.
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def escaped(text: str) -> str:
    """``text`` with every control character shown as ``\\xNN`` / ``\\uNNNN``: what a file,
    a recording or a page gave is printed and logged as text, never obeyed by the terminal
    (a vehicle named ``"\\x1b[2J"`` clears no screen)."""
    return _CONTROL.sub(_escape, text)


def _escape(match: re.Match) -> str:
    code = ord(match.group())
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


class GeoauvError(Exception):
    """Base of every mistake a user can make (bad file, bad value, infeasible request).

    ``source``: the file or option the mistake is in (None until someone knows it); the
    message is printed after it, ``"{source}: {message}"``. ``field`` and ``value``: the
    parameter a library function was given and its value (``"{field} = {value!r}: ..."``;
    the CLI shows the option instead, :meth:`as_option`). ``mentions``: other parameters
    the message names, as written in it (the CLI shows them as options too, :meth:`shown`).
    """

    def __init__(self, message: str, source: str | None = None, field: str | None = None,
                 value: object = None, mentions: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.message, self.source, self.field, self.value = message, source, field, value
        self.mentions = mentions

    def __str__(self) -> str:
        text = self.message
        if self.field is not None:
            value = os.fspath(self.value) if isinstance(self.value, os.PathLike) else self.value
            text = f"{self.field} = {value!r}: {text}"
        return f"{self.source}: {text}" if self.source else text

    def as_option(self, option: str) -> str:
        """The line as the CLI shows it when ``field`` came from ``option``:
        ``"--link tcp://h:1: cannot connect"``."""
        given = "" if self.value is True else f" {self.value}"  # a flag: its name alone
        text = f"{option}{given}: {self.message}"
        return f"{self.source}: {text}" if self.source else text

    def shown(self, options: Mapping[str, str]) -> str:
        """The line as the CLI shows it: the ``field`` and each of the ``mentions`` that came
        from an option (``options``: field -> option, such as ``"dask.ca"`` -> ``"--dask-ca"``)
        written as that option."""
        option = options.get(self.field or "")
        line = self.as_option(option) if option else str(self)
        for name in self.mentions:
            if name in options:
                line = re.sub(rf"(?<![\w.-]){re.escape(name)}(?![\w-])", options[name], line)
        return line

    def __reduce__(self):  # keeps the source (and a subclass's own fields) across processes
        return _rebuilt, (type(self), self.args, self.__dict__)


def _rebuilt(cls: type[GeoauvError], args: tuple, state: dict) -> GeoauvError:
    """Unpickle without calling ``__init__`` (subclasses may take other arguments)."""
    exc = cls.__new__(cls)
    exc.args = args
    exc.__dict__.update(state)
    return exc


@contextmanager
def attributed(source: str) -> Iterator[None]:
    """Give a :class:`GeoauvError` raised inside the block the ``source`` (an option such as
    ``"--failed-thrusters"``, or ``"m.toml: field 'mission.vehicle'"``) unless it has one."""
    try:
        yield
    except GeoauvError as exc:
        if exc.source is None:
            exc.source = source
        raise


class VehicleFileError(GeoauvError):
    """A vehicle file is missing, malformed, or has a field with a wrong value."""


class InputError(GeoauvError):
    """A value given on the command line or to the API is malformed or out of range."""


class MissionFileError(GeoauvError):
    """A mission file is missing, malformed, or has a field with a wrong value."""


class PlanError(GeoauvError):
    """A plan cannot be flown: a field is not decoupling, a motion is not realizable, or the
    thrusters would saturate. The message names the segment and what to change."""


class DataFileError(GeoauvError):
    """An experiment or component file (identification) is missing or malformed."""
