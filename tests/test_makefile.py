"""The Makefile's set-up (``make .venv/.installed``) run with a stand-in Python whose venv's
``geoauv`` only records its arguments: what the warm-up writes, and where."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# A stand-in for python3: ``-m venv DIR`` makes DIR/bin/python (accepts anything) and
# DIR/bin/geoauv (appends its arguments, one run a line, to $GEOAUV_CALLS).
FAKE_PYTHON = """#!/bin/sh
mkdir -p "$3/bin"
printf '#!/bin/sh\\nexit 0\\n' > "$3/bin/python"
printf '#!/bin/sh\\necho "$*" >> "$GEOAUV_CALLS"\\n' > "$3/bin/geoauv"
chmod +x "$3/bin/python" "$3/bin/geoauv"
"""


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_the_warm_up_writes_in_one_scratch_folder_and_removes_it(tmp_path: Path) -> None:
    """Every warm-up run writes under the one folder mktemp made (not '/a': the folder's
    name was set in the background lane only), which is gone once the set-up ends."""
    python = tmp_path / "python3"
    python.write_text(FAKE_PYTHON)
    python.chmod(0o755)
    (tmp_path / "pyproject.toml").write_text("")
    calls = tmp_path / "calls.txt"
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    done = subprocess.run(["make", "-f", str(ROOT / "Makefile"), f"PYTHON={python}",
                           ".venv/.installed"], cwd=tmp_path, capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin", "GEOAUV_CALLS": str(calls),
                               "TMPDIR": str(scratch)}, timeout=60)
    assert done.returncode == 0, done.stderr
    runs = calls.read_text().splitlines()
    outs = [Path(run.split("--out ")[1].split()[0]) for run in runs]
    assert len(outs) == 4
    assert {out.parent for out in outs} == {outs[0].parent}
    assert outs[0].parent.parent == scratch  # mktemp's folder, in $TMPDIR
    assert list(scratch.iterdir()) == []  # removed at the end
    assert (tmp_path / ".venv" / ".installed").exists()
