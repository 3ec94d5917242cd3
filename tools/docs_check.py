"""Run every command the docs show: each ```sh block of README.md and docs/*.md, and each
```python block, as written, in a scratch folder, each command with a time limit.

Run: ``make docs-check`` (``.ci/run`` calls it), or ``.venv/bin/python tools/docs_check.py
[FILE.md ...] [--list]``. A block runs in a scratch copy of the project's layout (the source,
examples, vehicles, benchmarks, docs and the virtual environment linked in, the firmware
copied, a fresh ``runs/``), with ``.venv/bin`` first on the PATH, so ``geoauv ...`` and
``.venv/bin/geoauv ...`` both work. A line ending in ``&`` is started in the background and
killed when its block ends; the servers (``geoauv vehicle-sim``, ``station``, ``replay``) pass
when they are still serving after a few seconds, and are killed then. Every other command must
exit 0 within the time limit. ``make test`` is not run again (CI runs it just before).

The files run side by side (``DOCS_CHECK_JOBS`` at a time, default 2: the machine's cores), each
file's blocks in order in its own scratch folder. A block that talks over the network (a
``tcp://`` link, ``--listen``, ``--http``, a server or ``mission fly``: fixed ports such as 5760
and the page's 8760) holds one lock from its first such command to its end, so two of them
never meet on a port. The files with such blocks start first (README.md, then the others in
order): their turns at the lock are then spent beside the other files' work, not after it
(``by_network``).

A command shown as written in more than one file runs once, in the first file (README.md,
then docs/*.md in order), when it stands alone in each: not in the background, not
networked, and every path it names that the project lacks (what it writes) named by no other
command of its file, so that no command of the file reads what it made or made what it reads
(``standalone``). The other files print it as ``same``, with the place where it ran.

Blocks whose info string says ``sh hardware`` (a brick, a radio, a USB port) or ``sh
benchmark`` (the measurements of README.md, docs/performance.md and docs/control.md:
minutes each, run by ``make bench``) are listed, not run. Exit code 1 when any command failed.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINKED = ("src", "examples", "vehicles", "benchmarks", "docs", "tests", ".venv", "pyproject.toml",
          "README.md")
COPIED = ("firmware", "Makefile")
SERVERS = re.compile(r"^(\S*/)?geoauv (vehicle-sim|station|replay)\b")
NETWORKED = re.compile(
    r"tcp://|--listen|--http|\bgeoauv (vehicle-sim|station|replay|mission fly)\b")
JOBS = max(1, int(os.environ.get("DOCS_CHECK_JOBS", "2")))
NOT_AGAIN = {"make test"}  # .ci/run runs it just before this check
SERVE_S = 8.0  # a server still up after this long is serving
LIMIT_S = float(os.environ.get("DOCS_CHECK_LIMIT_S", "600"))
SAME = "run at"  # the output of a command run once for several files
BLOCK = re.compile(r"^```(?P<info>[^\n`]*)\n(?P<body>.*?)^```", re.S | re.M)


@dataclass
class Block:
    file: str
    line: int
    info: str
    body: str


def blocks(files: list[Path]) -> list[Block]:
    """The ```sh and ```python blocks of ``files``, in order."""
    out = []
    for path in files:
        text = path.read_text(encoding="utf-8")
        for m in BLOCK.finditer(text):
            info = m.group("info").strip()
            if info.split(" ")[0] in ("sh", "python"):
                out.append(Block(str(path.relative_to(ROOT)), text[:m.start()].count("\n") + 1,
                                 info, m.group("body")))
    return out


def commands(body: str) -> list[str]:
    """The commands of a sh block: continuation lines joined, comments dropped."""
    joined = re.sub(r"\\\n\s*", " ", body)
    out = []
    for line in joined.splitlines():
        line = _strip_comment(line).strip()
        if line:
            out.append(line)
    return out


def _strip_comment(line: str) -> str:
    """The line without its ``# comment`` (outside quotes)."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k]
    return line


def scratch() -> Path:
    """A fresh folder laid out like the project (read-only parts linked, firmware copied)."""
    folder = Path(tempfile.mkdtemp(prefix="geoauv-docs-check-"))
    for name in LINKED:
        if (ROOT / name).exists():
            (folder / name).symlink_to(ROOT / name)
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, folder / name, ignore=shutil.ignore_patterns("build"))
        elif src.exists():
            shutil.copy(src, folder / name)
    return folder


def environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{ROOT / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["BROWSER"] = "true"  # `station --open` opens nothing on a check
    env["MPLBACKEND"] = "Agg"
    return env


def _start(command: str, folder: Path, env: dict) -> subprocess.Popen:
    return subprocess.Popen(["bash", "-c", command], cwd=folder, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.stdout.read() if proc.stdout else ""


def _wait_listening(command: str, proc: subprocess.Popen, limit_s: float = 120.0) -> None:
    """Until the background command's --listen HOST:PORT accepts connections (or it ended)."""
    m = re.search(r"--listen (\S+):(\d+)", command)
    if not m:
        time.sleep(2.0)
        return
    end = time.monotonic() + limit_s
    while time.monotonic() < end and proc.poll() is None:
        try:
            socket.create_connection((m.group(1), int(m.group(2))), timeout=1.0).close()
            return
        except OSError:
            time.sleep(0.5)


def run_sh(block: Block, folder: Path, env: dict, network: threading.Lock,
           same: dict[tuple[str, str], str]) -> Iterator[tuple[str, bool, str, float]]:
    """Run a block's commands in order; results (command, passed, output tail, seconds).
    From its first networked command to its end the block holds ``network``; a command in
    ``same`` is not run (its output says where it runs)."""
    background, held = [], False
    try:
        for command in commands(block.body):
            if (block.file, command) in same:
                yield (command, True, f"{SAME} {same[(block.file, command)]}", 0.0)
                continue
            if not held and NETWORKED.search(command):
                network.acquire()
                held = True
            began = time.perf_counter()
            if command in NOT_AGAIN:
                yield (command, True, "skipped: CI runs it just before", 0.0)
                continue
            if command.endswith("&"):
                proc = _start(command[:-1], folder, env)
                background.append((command, proc))
                _wait_listening(command, proc)
                if proc.poll() not in (None, 0):
                    yield ((command, False, _stop(proc)[-2000:], 0.0))
                continue
            proc = _start(command, folder, env)
            server = bool(SERVERS.match(command))
            try:
                proc.wait(SERVE_S if server else LIMIT_S)
                passed = proc.returncode == 0
            except subprocess.TimeoutExpired:
                passed = server  # a server still serving is what was asked for
            output = _stop(proc)
            yield ((command, passed, output[-2000:], time.perf_counter() - began))
        for command, proc in background:
            alive = proc.poll() is None
            output = _stop(proc)
            if not alive and proc.returncode != 0:
                yield (command, False, output[-2000:], 0.0)
    finally:
        for _, proc in background:
            _stop(proc)
        if held:
            network.release()


def run_python(block: Block, folder: Path, env: dict, network: threading.Lock,
               same: dict[tuple[str, str], str]) -> list[tuple[str, bool, str, float]]:
    """Run a python block as a script; ``network`` is held if it talks over the network."""
    script = folder / f"block-{Path(block.file).stem}-{block.line}.py"
    script.write_text(block.body, encoding="utf-8")
    began = time.perf_counter()
    with network if NETWORKED.search(block.body) else nullcontext():
        proc = _start(f"{ROOT / '.venv' / 'bin' / 'python'} {script.name}", folder, env)
        try:
            proc.wait(LIMIT_S)
            passed = proc.returncode == 0
        except subprocess.TimeoutExpired:
            passed = False
        output = _stop(proc)
    return [(f"python block ({len(block.body.splitlines())} lines)", passed, output[-2000:],
             time.perf_counter() - began)]


PATH_LIKE = re.compile(r"/|\.[A-Za-z0-9]+$")


def _paths(command: str) -> set[str]:
    """The words of a command that name files (a slash or an extension), options aside."""
    return {w for w in command.replace("=", " ").split()
            if PATH_LIKE.search(w) and not w.startswith("-")}


def standalone(command: str, others: list[str]) -> bool:
    """True when ``command`` neither reads nor writes what another command of its file
    (``others``) names: every path it names that the project lacks is named by none of them."""
    if command.endswith("&") or NETWORKED.search(command) or command in NOT_AGAIN \
            or re.search(r"&&|;|\bcd\b", command):
        return False
    made = [w.rstrip("/") for w in _paths(command) if not (ROOT / w).exists()]
    return not any(_within(a, b.rstrip("/")) or _within(b.rstrip("/"), a)
                   for other in others for b in _paths(other) for a in made)


def _within(path: str, folder: str) -> bool:
    """``path`` is ``folder`` or lies in it (as text: runs/a/x.mcap lies in runs/a)."""
    return path == folder or path.startswith(folder + "/")


def repeated(by_file: dict[str, list[Block]]) -> dict[tuple[str, str], str]:
    """(file, command) -> the place where the same command runs, for each command shown in
    several files that stands alone in each (every copy but the first)."""
    first: dict[str, str] = {}
    same: dict[tuple[str, str], str] = {}
    for file, file_blocks in by_file.items():
        shown = [(b.line, c) for b in file_blocks if b.info == "sh" for c in commands(b.body)]
        for k, (line, command) in enumerate(shown):
            if not standalone(command, [c for j, (_, c) in enumerate(shown) if j != k]):
                continue
            words = " ".join(command.split())  # as written, up to the spaces between words
            if words in first and not first[words].startswith(file + ":"):
                same[(file, command)] = first[words]
            else:
                first.setdefault(words, f"{file}:{line}")
    return same


def check_file(file_blocks: list[Block], network: threading.Lock, say: threading.Lock,
               same: dict[tuple[str, str], str]) -> tuple[int, list[str]]:
    """Run one file's blocks in order in one scratch folder: (commands run, failed places);
    a command in ``same`` is not run again (it runs at the place given)."""
    folder, env, ran, failed = scratch(), environment(), 0, []
    try:
        for block in file_blocks:
            where = f"{block.file}:{block.line}"
            run = run_sh if block.info.startswith("sh") else run_python
            for command, passed, output, seconds in run(block, folder, env, network,
                                                        same):
                if output.startswith(SAME):
                    with say:
                        print(f"  same   0.0 s  {where}: {command} ({output})", flush=True)
                    continue
                ran += 1
                with say:
                    print(f"  {'ok  ' if passed else 'FAIL'} {seconds:6.1f} s  {where}: "
                          f"{command}", flush=True)
                    if not passed:
                        failed.append(where)
                        print("      " + output.strip().replace("\n", "\n      "), flush=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return ran, failed


def runnable(files: list[Path], listing: bool) -> dict[str, list[Block]]:
    """The blocks to run, by file (in the files' order); prints those only listed."""
    by_file: dict[str, list[Block]] = {}
    for block in blocks(files):
        where = f"{block.file}:{block.line}"
        tag = block.info.split(" ")[1] if " " in block.info else ""
        if tag in ("hardware", "benchmark"):
            for command in commands(block.body):
                print(f"  listed ({tag}, not run) {where}: {command}")
        elif listing:
            for command in (commands(block.body) if block.info == "sh" else ["python block"]):
                print(f"  {where}: {command}")
        else:
            by_file.setdefault(block.file, []).append(block)
    return by_file


def _talks(block: Block) -> bool:
    """The block talks over the network (it will hold the lock)."""
    shown = commands(block.body) if block.info.startswith("sh") else [block.body]
    return any(NETWORKED.search(c) for c in shown)


def by_network(by_file: dict[str, list[Block]]) -> list[list[Block]]:
    """The files' blocks, the files that talk over the network first (each group in order)."""
    return sorted(by_file.values(), key=lambda bs: not any(_talks(b) for b in bs))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=Path,
                        help="Markdown files (default README.md and docs/*.md)")
    parser.add_argument("--list", action="store_true", help="list the commands, run nothing")
    args = parser.parse_args()
    files = [p.resolve() for p in args.files] or [ROOT / "README.md",
                                                   *sorted((ROOT / "docs").glob("*.md"))]
    began = time.perf_counter()
    by_file = runnable(files, args.list)
    if args.list:
        return 0
    network, say, same = threading.Lock(), threading.Lock(), repeated(by_file)
    with ThreadPoolExecutor(JOBS) as pool:
        results = list(pool.map(lambda bs: check_file(bs, network, say, same),
                                by_network(by_file)))
    ran = sum(r for r, _ in results)
    failed = [where for _, f in results for where in f]
    print(f"docs-check: {ran} commands, {len(failed)} failed, {len(same)} shown again "
          f"elsewhere run once, {time.perf_counter() - began:.0f} s ({JOBS} files at a time)")
    for where in failed:
        print(f"  failed: {where}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
