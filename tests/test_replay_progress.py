"""``pywinch replay`` shows a progress bar for long logs on a terminal, and only there."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    where = tmp_path_factory.mktemp("progress")
    scenario = where / "long.toml"
    scenario.write_text(
        'name = "long"\nduration = 25.0\nseed = 3\n[profile]\nkind = "repeated_cycles"\n'
    )
    log = where / "long.log"
    cmd = [sys.executable, "-m", "pywinch", "simulate", str(scenario), "-o", str(log)]
    subprocess.run(cmd, check=True, capture_output=True)
    assert log.stat().st_size > 5_000_000  # "long": the bar's lower limit
    return log


def _replay_on_a_terminal(log: Path) -> tuple[int, str, str]:
    """Run replay with standard error on a pseudo-terminal; (status, stdout, terminal)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "pywinch", "replay", str(log)],
        stdout=subprocess.PIPE,
        stderr=slave,
        text=True,
    )
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the pty is closed once the process has exited
            break
        if not chunk:
            break
        seen += chunk
    out = proc.stdout.read() if proc.stdout else ""
    os.close(master)
    return proc.wait(), out, seen.decode("utf-8", "replace")


@pytest.mark.parametrize(
    "kind", ["clean", "garbage", "lost"], ids=["fast path", "malformed line", "frame by frame"]
)
def test_replay_of_a_long_log_shows_progress_on_a_terminal(
    long_log: Path, tmp_path: Path, kind: str
) -> None:
    log = long_log
    if kind == "garbage":  # one malformed line: counted, the log stays on the fast path
        log = tmp_path / "with-garbage.log"
        log.write_bytes(long_log.read_bytes() + b"garbage\n")
    elif kind == "lost":  # a lost frame half-way: the fast path gives up, frame by frame
        lines = long_log.read_bytes().splitlines(keepends=True)
        lost = next(k for k in range(len(lines) // 2, len(lines)) if b" 101#" in lines[k])
        log = tmp_path / "with-a-lost-frame.log"
        log.write_bytes(b"".join(lines[:lost] + lines[lost + 1 :]))
    status, out, terminal = _replay_on_a_terminal(log)
    assert status == 0, terminal
    assert "alarm timeline:" in out
    steps = [s for s in terminal.split("\r") if s.startswith("[")]
    percents = [float(s.split("]")[1].split("%")[0]) for s in steps]
    if kind != "lost":  # one pass: read and diagnosed as it is read
        assert "diagnosis (fast path)" in terminal and "frame by frame" not in terminal
    else:  # the fast path gives up at the lost frame; the bar starts over
        last_start = max(k for k in range(len(percents)) if k == 0 or percents[k] < percents[k - 1])
        assert last_start > 0
        steps, percents = steps[last_start:], percents[last_start:]
        assert "frame by frame:" in steps[0]
    assert "done" in steps[-1]
    assert len(steps) >= 5, terminal  # the bar moved
    assert percents == sorted(percents) and percents[-1] == 100.0


def test_no_progress_bar_when_standard_error_is_not_a_terminal(long_log: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "pywinch", "replay", str(long_log)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0
    assert "[#" not in done.stderr and "%" not in done.stderr
