"""``pywinch monitor``: the dashboard rendered at 80x24, on the virtual bus and in tmux."""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
import textwrap
import threading
import time
import uuid
from pathlib import Path

import pytest
from rich.console import Console

from pywinch.bus import open_bus
from pywinch.cli.main import main
from pywinch.diagnosis.design import load_design
from pywinch.hil import HostOptions, build_node, serve
from pywinch.monitor_view import BusCounter, MonitorState, render, snapshot, watch
from pywinch.plant import FaultEvent, Scenario
from tests.conftest import REPO
from tests.diagnosis_support import Until, plant_frames, session

RESIDUALS = load_design().residuals


def _scenario(onset: float, seconds: float) -> Scenario:
    sc = Scenario(name="monitor", duration=seconds, seed=5, profile={"kind": "lower_hoist"})
    sc.faults.append(FaultEvent("f1", "set", 15.6, onset))  # stator resistance x3: r9
    return sc


def _screen(state: MonitorState) -> str:
    console = Console(record=True, width=80, height=24, file=io.StringIO())
    console.print(render(state))
    return console.export_text()


def _check_fits(text: str) -> list[str]:
    lines = text.rstrip("\n").split("\n")
    assert len(lines) <= 24, f"{len(lines)} lines"
    assert all(len(line) <= 80 for line in lines)
    return lines


def _state_after(frames: list[tuple[float, int, bytes]]) -> MonitorState:
    s = session()
    counter = BusCounter(s.db)
    for t, fid, data in frames:
        counter.note(t, t, fid, data)
        s.push(t, fid, data)
    s.step(flush=True)
    return snapshot(s, counter, frames[-1][0], source="virtual:test", started=0.0)


def test_render_of_a_fault_fits_80x24_with_the_lamp_lit() -> None:
    text = _screen(_state_after(plant_frames(_scenario(2.0, 4.0))))
    lines = _check_fits(text)
    assert "ALARM" in lines[0] and "sends nothing" in lines[0]
    for r in RESIDUALS:
        assert f"○{r}" in text or f"●{r}" in text, r
    assert "●r9" in text and "○r20" in text  # fired / not fired
    assert "●f1" in text and "○f3" in text
    assert "ISOLATED f1" in text
    assert "frames/s" in text and "load ≈" in text
    assert "i_a/b/c" in text and " A" in text and "z_pl" in text and " m" in text
    # the event list: the alarm's latest events (the ranking's "updated" may follow "raised")
    assert "raised" in text or "updated" in text


def test_render_of_a_healthy_bus() -> None:
    text = _screen(_state_after(plant_frames("healthy", 3.0)))
    _check_fits(text)
    assert " OK " in text.split("\n")[0]
    assert "●" not in text
    assert "no fault" in text
    assert "lost Cur 0" in text


def test_monitor_on_the_virtual_bus_with_the_plant_in_a_thread() -> None:
    """The plant (C++ node, real time) and the monitor's loop on one python-can virtual bus:
    the fault lights r9 and f1, and the monitor sends nothing (the plant receives nothing)."""
    channel = f"pywinch-monitor-{uuid.uuid4().hex[:8]}"
    node = build_node(_scenario(1.5, 10.0))
    plant_bus = open_bus("virtual", channel)
    monitor_bus = open_bus("virtual", channel)
    stop = threading.Event()
    plant = threading.Thread(
        target=serve, args=(plant_bus, node, HostOptions(duration=10.0), stop, io.StringIO())
    )
    s = session()
    counter = BusCounter(s.db)
    states: list[MonitorState] = []
    plant.start()
    try:
        # 4 s of plant time (the onset at 1.5 s), every frame of it received, however late a
        # loaded machine runs the plant and the monitor (the frames carry wall-clock stamps)
        def seen() -> bool:
            return node.time >= 4.0 and counter.total >= int(node.stats()["frames_sent"])

        last = watch(monitor_bus, s, counter, should_stop=Until(seen, "4 s of plant time"),
                     on_refresh=states.append, source=f"virtual:{channel}")  # fmt: skip
    finally:
        stop.set()
        plant.join()
        plant_bus.shutdown()
        monitor_bus.shutdown()
    assert len(states) >= 2
    assert node.stats()["rx_frames"] == 0  # a viewer: not one frame sent
    assert counter.total > 5000
    assert last.frames_per_s > 0
    text = _screen(last)
    _check_fits(text)
    assert "●r9" in text and "●f1" in text
    for r in RESIDUALS:
        assert r in text


def test_monitor_once_prints_a_snapshot(capsys: pytest.CaptureFixture[str]) -> None:
    channel = f"pywinch-monitor-{uuid.uuid4().hex[:8]}"
    node = build_node(Scenario(name="healthy", duration=10.0, seed=2))
    plant_bus = open_bus("virtual", channel)
    stop = threading.Event()
    plant = threading.Thread(
        target=serve, args=(plant_bus, node, HostOptions(duration=10.0), stop, io.StringIO())
    )
    plant.start()
    try:
        rc = main(["monitor", "-i", "virtual", "-c", channel, "--once", "--duration", "1.5"])
    finally:
        stop.set()
        plant.join()
        plant_bus.shutdown()
    assert rc == 0
    out = capsys.readouterr().out
    assert "pywinch monitor" in out and "frames/s" in out
    for r in RESIDUALS:
        assert r in out


def test_monitor_shows_a_bus_gone_silent_as_sensors_lost(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Half a second of frames, then nothing: the snapshot a second later says SENSOR LOST
    for every sensor, not a healthy bus frozen at its last values."""
    import can

    from tests.diagnosis_support import healthy_frames

    channel = f"pywinch-monitor-silent-{uuid.uuid4().hex[:8]}"
    sender = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)

    def send_then_stop() -> None:
        time.sleep(0.3)  # the monitor is listening
        for t, fid, data in healthy_frames(0.5):
            sender.send(
                can.Message(timestamp=t, arbitration_id=fid, data=data, is_extended_id=False)
            )

    thread = threading.Thread(target=send_then_stop)
    thread.start()
    try:
        rc = main(["monitor", "-i", "virtual", "-c", channel, "--once", "--duration", "1.5"])
    finally:
        thread.join()
        sender.shutdown()
    assert rc == 0
    out = capsys.readouterr().out
    assert "SENSOR LOST" in out
    assert out.count(" LOST") >= 7  # the lamp and the seven sensor messages


def test_monitor_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["monitor", "-c", "x", "-i", "virtual", "--duration", "0"]) == 2
    assert "--duration must be > 0" in capsys.readouterr().err
    assert main(["monitor", "-c", "x", "-i", "no-such-interface", "--once"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pywinch monitor: error:") and err.count("\n") == 1
    with pytest.raises(SystemExit):
        main(["monitor"])  # -c is required


_HARNESS = """
import sys, threading
sys.path.insert(0, {repo!r})
from pywinch.bus import open_bus
from pywinch.cli.main import main
from pywinch.hil import HostOptions, build_node, serve
from pywinch.plant import FaultEvent, Scenario
sc = Scenario(name="tmux", duration=30.0, seed=5, profile={{"kind": "lower_hoist"}})
sc.faults.append(FaultEvent("f1", "set", 15.6, 1.5))
bus = open_bus("virtual", "tmux")
stop = threading.Event()
log = open({log!r}, "w")
plant = threading.Thread(target=serve, args=(bus, build_node(sc), HostOptions(duration=30.0),
                                             stop, log))
plant.start()
try:
    rc = main(["monitor", "-i", "virtual", "-c", "tmux", "--duration", "{seconds}"])
finally:
    stop.set(); plant.join(); bus.shutdown()
print("harness exit", rc, flush=True)
"""


def _tmux(*args: str) -> str:
    done = subprocess.run(["tmux", *args], capture_output=True, text=True, check=True)
    return done.stdout


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")
def test_monitor_in_a_headless_80x24_tmux(tmp_path: Path) -> None:
    """The live dashboard (rich.live, alternate screen) in a detached 80x24 tmux session: the
    plant thread and ``pywinch monitor`` run in one process on the virtual bus."""
    script = tmp_path / "harness.py"
    script.write_text(textwrap.dedent(_HARNESS.format(repo=str(REPO), log=str(tmp_path / "p"),
                                                      seconds=6)))  # fmt: skip
    name = f"pywinch-test-{uuid.uuid4().hex[:8]}"
    cmd = f"{sys.executable} {script} 2>{tmp_path / 'err'}"
    _tmux("new-session", "-d", "-s", name, "-x", "80", "-y", "24", "-e", "TERM=xterm-256color",
          "sh", "-c", f"{cmd}; echo done; sleep 60")  # fmt: skip
    live = ""
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            screen = _tmux("capture-pane", "-p", "-t", name)
            if "done" in screen.split():
                break
            if "●r9" in screen and "frames/s" in screen and "harness exit" not in screen:
                live = screen  # the live dashboard (alternate screen), not the final print
            time.sleep(0.3)
        final = _tmux("capture-pane", "-p", "-t", name)
    finally:
        subprocess.run(["tmux", "kill-session", "-t", name], check=False)
    err = (tmp_path / "err").read_text()
    assert "Traceback" not in err and "Traceback" not in final, err
    assert live, f"the dashboard never showed the fired lamp:\n{final}\n{err}"
    lines = live.rstrip("\n").split("\n")
    assert len(lines) <= 24 and all(len(line) <= 80 for line in lines)
    assert "pywinch monitor" in live and "●f1" in live
    for r in RESIDUALS:
        assert r in live
    assert "harness exit 0" in final and "pywinch monitor:" in err


def test_render_shows_the_leader_its_confidence_and_its_size() -> None:
    """f1 on a lower/hoist cycle: once the ranking names f1, the outcome line gives its
    confidence and ΔR_s in Ω; the gateway line shows the GW_Diagnosis frames on the bus (here
    the session's own, as a gateway on the bus would send them)."""
    s = session()
    counter = BusCounter(s.db)
    frames = plant_frames(_scenario(2.0, 8.0))
    for t, fid, data in frames:
        counter.note(t, t, fid, data)
        s.push(t, fid, data)
        s.step()
        for f in s.due(t):
            counter.note(t, t, f.frame_id, f.data)
    s.step(flush=True)
    text = _screen(snapshot(s, counter, frames[-1][0], source="virtual:test", started=0.0))
    _check_fits(text)
    assert "lead f1 p " in text and " Ω (" in text  # ΔR_s and R_s now
    gateway = next(line for line in text.split("\n") if line.startswith("gateway:"))
    assert "lead f1 p " in gateway and " Ohm" in gateway  # the bus's unit
