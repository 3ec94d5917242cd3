"""One writer for output folders: stage, then rename; nothing left behind on failure.

Every command that writes a folder of results (``--out DIR``) writes through
:class:`OutputFolder`:

- The target is checked first, without touching the disk: a file in its place is one clear
  error line, and nothing is created before the run's inputs have been checked.
- The results are written into a hidden staging folder ``.geoauv-stage-PID-XXXX`` beside the
  target (in the nearest folder that exists). Only when everything is written are the files
  moved into the target (created then, with its parents); each move is a rename.
- On any failure, Ctrl-C included, the staging folder is removed and the target is left as
  it was: not created, and no file in it touched. Files in the target that the run does not
  write are never touched; files of the same name are replaced only by a complete run.
- A run killed outright (kill -9) cannot clean up; its staging folder is removed by the next
  run that writes beside it, once the process named in the folder's name is gone.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path
from types import TracebackType

from geoauv.errors import InputError

STAGE_PREFIX = ".geoauv-stage-"
_STAGE_NAME = re.compile(re.escape(STAGE_PREFIX) + r"(\d+)-")


class OutputFolder:
    """``with OutputFolder("runs/m1") as stage: write into stage`` -> files moved to runs/m1.

    ``written`` lists the final paths after a successful ``with`` block.
    """

    def __init__(self, path: str | Path, option: str = "--out") -> None:
        if not str(path).strip():
            raise InputError(f"{option} {str(path)!r}: empty: expected a folder path (write "
                             "'.' for the current folder)")
        self.target, self.option = Path(path), option
        self.written: list[Path] = []
        self._stage: Path | None = None
        if self.target.exists() and not self.target.is_dir():
            raise InputError(f"{option} {path}: exists and is not a folder: expected a folder")
        base = _nearest_folder(self.target.parent)
        writable = [base] + ([self.target] if self.target.is_dir() else [])
        if base is None or not all(os.access(d, os.W_OK | os.X_OK) for d in writable):
            raise InputError(f"{option} {path}: cannot write there: expected a folder path "
                             "you can write to")
        self._base = base

    def __enter__(self) -> Path:
        clean_stale_stages(self._base)
        try:
            self._stage = Path(tempfile.mkdtemp(prefix=f"{STAGE_PREFIX}{os.getpid()}-",
                                                dir=self._base))
        except OSError as exc:
            raise InputError(f"{self.option} {self.target}: cannot write there: "
                             f"{exc.strerror}") from None
        return self._stage

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if kind is None:
                self._commit()
        finally:
            shutil.rmtree(self._stage, ignore_errors=True)

    def _commit(self) -> None:
        items = sorted(self._stage.iterdir())
        try:
            self.target.mkdir(parents=True, exist_ok=True)
            for item in items:
                destination = self.target / item.name
                if destination.is_dir():
                    raise IsADirectoryError(21, "a folder has the name of an output file",
                                            str(destination))
                item.replace(destination)
                self.written.append(destination)
        except OSError as exc:
            raise InputError(f"{self.option} {self.target}: cannot write "
                             f"{Path(exc.filename or self.target).name}: {exc.strerror}"
                             ) from None


class OutputFile(OutputFolder):
    """One file (``--plot x.png``) written the same way: checked first, staged, renamed.

    ``with OutputFile("figs/x.png", "--plot") as path: draw into path``.
    """

    def __init__(self, path: str | Path, option: str) -> None:
        if not str(path).strip():
            raise InputError(f"{option} {str(path)!r}: empty: expected a file name")
        path = Path(path)
        if path.is_dir():
            raise InputError(f"{option} {path}: is a folder: expected a file name")
        try:
            super().__init__(path.parent, option)
        except InputError:
            raise InputError(f"{option} {path}: cannot write there: expected a file path in "
                             "a folder you can write to") from None
        self._name = path.name

    def __enter__(self) -> Path:
        return super().__enter__() / self._name


def _nearest_folder(path: Path) -> Path | None:
    """``path`` or its nearest existing ancestor, if that is a folder."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate if candidate.is_dir() else None
    return Path.cwd()


def clean_stale_stages(folder: Path) -> list[Path]:
    """Remove staging folders in ``folder`` whose process has ended; return what was removed."""
    removed = []
    for item in folder.glob(f"{STAGE_PREFIX}*"):
        match = _STAGE_NAME.match(item.name)
        if match and item.is_dir() and not _alive(int(match.group(1))):
            shutil.rmtree(item, ignore_errors=True)
            removed.append(item)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True
