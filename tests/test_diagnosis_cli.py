"""``pywinch replay``, ``calibrate`` and ``diagnose`` as a user runs them."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from pywinch.bus import open_bus
from pywinch.cli.main import main
from pywinch.dbc import default_dbc
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.live import run_live
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.hil import HostOptions, build_node, serve
from pywinch.plant import FaultEvent, Scenario
from tests.diagnosis_support import Drained, Until


def _pywinch(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pywinch", *args], capture_output=True, text=True, check=False
    )


@pytest.fixture(scope="module")
def bias_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("logs") / "bias.log"
    done = _pywinch("simulate", "current_sensor_bias", "-o", str(path), "--duration", "20")
    assert done.returncode == 0, done.stderr
    return path


def test_replay_prints_the_alarm_timeline_and_exits_1_on_alarm(bias_log: Path) -> None:
    done = _pywinch("replay", str(bias_log), "--json")
    assert done.returncode == 1, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    kinds = {r["type"] for r in records}
    assert {"injection", "alarm", "residual", "summary"} <= kinds
    first = next(r for r in records if r["type"] == "alarm" and r["event"] == "raised")
    assert 15.0 < first["time"] < 16.0
    summary = records[-1]
    assert "f3" in summary["candidates"]
    text = _pywinch("replay", str(bias_log))
    assert "alarm timeline:" in text.stdout and "raised" in text.stdout


def test_replay_of_a_missing_log_is_one_clear_line(tmp_path: Path) -> None:
    done = _pywinch("replay", str(tmp_path / "nope.log"))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "nope.log" in done.stderr
    assert "Traceback" not in done.stderr


def test_replay_of_a_log_without_winch_frames(tmp_path: Path) -> None:
    log = tmp_path / "other.log"
    log.write_text("(1.000000) can0 7FF#00\n(1.100000) can0 123#0102\ngarbage line\n")
    done = _pywinch("replay", str(log))
    assert done.returncode == 2
    assert "no winch sensor frames" in done.stderr


def test_calibrate_writes_a_file_and_keeps_an_existing_one(tmp_path: Path, bias_log: Path) -> None:
    log = tmp_path / "healthy.log"
    assert _pywinch("simulate", "healthy", "-o", str(log), "--duration", "12").returncode == 0
    out = tmp_path / "cal.toml"
    done = _pywinch("calibrate", str(log), "-o", str(out), "--mtbfa-hours", "24")
    assert done.returncode == 0, done.stderr
    cal = load_calibration(out)
    assert cal.mtbfa_hours == 24.0
    assert set(cal.residuals) >= set(load_design().residuals)
    again = _pywinch("calibrate", str(log), "-o", str(out))
    assert again.returncode == 2 and "exists" in again.stderr


def test_coverage_with_a_drive_that_sends_currents_and_angle_only(tmp_path: Path) -> None:
    cfg = tmp_path / "drive.toml"
    cfg.write_text('measurements = ["i_a", "i_b", "i_c", "theta_r"]\n')
    done = _pywinch("diagnose", "--coverage", "--config", str(cfg), "--json")
    assert done.returncode == 0, done.stderr
    cov = json.loads(done.stdout)
    assert cov["residuals"] == ["r7"]
    assert cov["detectable"] == ["f3"]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("nonsense = 1\n", "unknown key(s) nonsense"),
        ('measurements = ["i_x"]\n', "unknown measurement(s) i_x"),
        ("[model]\nR_z = 1.0\n", "unknown model parameter(s): R_z"),
        ("[model\n", "not valid TOML"),
    ],
)
def test_config_errors_are_reported_at_start_up(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, message: str
) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(content)
    assert main(["diagnose", "--coverage", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(cfg) in err


def test_diagnose_needs_a_channel() -> None:
    assert main(["diagnose"]) == 2


@pytest.mark.slow
def test_live_service_with_the_plant_in_the_loop_on_the_virtual_bus() -> None:
    """The plant (C++ core via pybind11, hosted as pywinch plant) and the service on one
    python-can virtual bus, in real time: a current-sensor bias is detected and isolated."""
    sc = Scenario(name="loop", duration=6.0, seed=21, profile={"kind": "lower_hoist"})
    sc.faults.append(FaultEvent("f3", "offset", 0.05, 3.0))
    node = build_node(sc)
    plant_bus = open_bus("virtual", "pywinch-test-loop")
    diag_bus = open_bus("virtual", "pywinch-test-loop", receive_own_messages=False)
    stop = threading.Event()
    plant = threading.Thread(
        target=serve, args=(plant_bus, node, HostOptions(time_scale=1.0, duration=6.0), stop)
    )
    session = DiagnosisSession(default_dbc(), load_design(), load_calibration(), nominal_model())
    started = time.time()  # plant time 0 (frames carry wall-clock stamps on this bus)
    drained = Drained()  # a loaded machine leaves frames queued when the plant is done
    done = Until(lambda: not plant.is_alive() and drained.done([node]), "the plant's frames")
    plant.start()
    try:
        run_live(session, diag_bus, listen_only=False, should_stop=done, on_frame=drained.on_frame)
    finally:
        stop.set()
        plant.join()
        plant_bus.shutdown()
        diag_bus.shutdown()
    raised = [e for e in session.alarms.events if e.kind == "raised"]
    assert raised, "no alarm in the loop"
    assert raised[0].time - started > 3.0  # after the onset (the service may start later)
    assert "f3" in session.diag.isolation().candidates
    assert session.sent_count["GW_Alarm"] > 0
    assert session.diag.assembler.stats.samples > 5000


def test_a_clean_log_read_into_arrays_replays_like_frame_by_frame(bias_log: Path) -> None:
    import numpy as np

    from pywinch.diagnosis.replay import frames_from_log, replay, replay_arrays
    from pywinch.logs.arrays import candump_arrays, frame_arrays

    fa = candump_arrays(bias_log)
    assert fa is not None
    ref = frame_arrays(list(frames_from_log(bias_log)))
    for name in ("time", "frame_id", "length", "payload"):
        assert np.array_equal(getattr(fa, name), getattr(ref, name)), name

    def session() -> DiagnosisSession:
        return DiagnosisSession(
            default_dbc(), load_design(), load_calibration(), nominal_model(), record=True
        )

    fast = replay_arrays(session(), fa)
    assert fast is not None
    slow = replay(session(), frames_from_log(bias_log))  # a generator: frame by frame
    assert [(e.time, e.kind, e.residuals) for e in fast.events] == [
        (e.time, e.kind, e.residuals) for e in slow.events
    ]
    bare = bias_log.with_name("bare.log")  # candump's own -L lines have no direction
    bare.write_text(bias_log.read_text().replace(" T\n", "\n"))
    fa_bare = candump_arrays(bare)
    assert fa_bare is not None and np.array_equal(fa_bare.payload, fa.payload)
    bad = bias_log.with_name("bad.log")
    bad.write_text(bias_log.read_text() + "garbage\n")
    assert candump_arrays(bad) is None


def test_a_wall_clock_log_shows_plant_seconds_on_either_path(
    bias_log: Path, tmp_path: Path
) -> None:
    """A log recorded by candump on a live bus carries wall-clock stamps; its times are
    shown from its first frame, whether the fast path takes it (clean) or not (one frame
    lost sends it frame by frame)."""
    from pywinch.diagnosis.replay import replay_log

    clean = tmp_path / "wall.log"
    with bias_log.open() as src, clean.open("w") as out:
        for line in src:
            stamp, rest = line.split(") ", 1)
            out.write(f"({float(stamp[1:]) + 1_797_000_000.0:.6f}) {rest}")
    lines = clean.read_text().splitlines(keepends=True)
    lossy = tmp_path / "wall-lossy.log"
    lossy.write_text("".join(lines[:5000] + lines[5001:]))
    files = argparse.Namespace(dbc=None, design=None, config=None, calibration=None)
    fast, slow = replay_log(clean, files), replay_log(lossy, files)
    assert fast.fast and not slow.fast
    assert fast.log_start == slow.log_start == fast.time_offset > 1e9
    for result in (fast, slow):
        raised = next(e for e in result.events if e.kind == "raised")
        assert 15.0 < result.plant_time(raised.time) < 16.0
        assert 14.9 < result.plant_time(result.injections[0][0]) < 15.1


@pytest.mark.parametrize("listen_only", [True, False])
def test_listen_only_sends_nothing_at_all(bias_log: Path, listen_only: bool) -> None:
    """The bias log's frames (their own timestamps kept) through the live service on a
    python-can virtual bus; an observer on the same bus sees every frame the service sends.
    Listen-only: alarms are raised, and not one frame reaches the bus."""
    import can

    from pywinch.diagnosis.replay import frames_from_log

    frames = [f for f in frames_from_log(bias_log) if f[0] <= 17.0]  # f3 at 15 s
    channel = f"pywinch-test-listen-{listen_only}"
    sender = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    observer = can.Bus(interface="virtual", channel=channel)
    service_bus = can.Bus(interface="virtual", channel=channel)
    for t, fid, data in frames:
        sender.send(can.Message(timestamp=t, arbitration_id=fid, data=data, is_extended_id=False))
    session = DiagnosisSession(default_dbc(), load_design(), load_calibration(), nominal_model())
    try:
        run_live(
            session,
            service_bus,
            listen_only=listen_only,
            should_stop=lambda: session.diag.assembler.stats.frames >= len(frames),
        )
        seen = []
        while (msg := observer.recv(timeout=0)) is not None:
            seen.append(msg)
    finally:
        for bus in (sender, observer, service_bus):
            bus.shutdown()
    assert any(e.kind == "raised" for e in session.alarms.events)
    ours = [m for m in seen if m.timestamp > 1e6]  # the service's frames: wall-clock stamps
    gateway = {m.frame_id for m in default_dbc().messages if m.name.startswith("GW_")}
    if listen_only:
        assert ours == []
    else:
        assert ours and {m.arbitration_id for m in ours} <= gateway
        alarm_id = default_dbc().get_message_by_name("GW_Alarm").frame_id
        assert alarm_id in {m.arbitration_id for m in ours}


_DIAGNOSE_CHILD = r"""
import json, select, signal, subprocess, sys, time
import can
from pywinch.diagnosis.replay import frames_from_log
subprocess.run("ip link set lo up && ip link set lo multicast on && "
               "ip route add 224.0.0.0/4 dev lo", shell=True, check=True)
group, log, scale = "239.74.163.3", sys.argv[1], 0.25
diag = subprocess.Popen([sys.executable, "-m", "pywinch", "diagnose", "-i", "udp_multicast",
                         "-c", group, "--json", "--duration", "900",
                         "--time-scale", str(scale)],
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
started = b""
while b"pywinch diagnose on" not in started:  # listening
    started += diag.stderr.readline()
frames = [f for f in frames_from_log(log) if 12.0 <= f[0] <= 16.0]  # f3 from 15 s
lines, live = [], False
with can.Bus(interface="udp_multicast", channel=group) as tx:
    # At a quarter of real time, and never catching up in a burst after a stall of this
    # process (a loaded machine): a burst overflows the service's socket, frames are lost.
    due = time.monotonic()
    for k, (t, fid, data) in enumerate(frames):
        if k:
            due = max(due + (t - frames[k - 1][0]) / scale, time.monotonic())
        while (delay := due - time.monotonic()) > 0:
            time.sleep(delay)
        tx.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
        while select.select([diag.stdout], [], [], 0)[0]:
            line = diag.stdout.readline()
            lines.append(line.decode())
            live = live or (b'"raised"' in line and diag.poll() is None)
    deadline = time.monotonic() + 600  # a bound on a hang: the service may be far behind
    while not live and time.monotonic() < deadline:
        if select.select([diag.stdout], [], [], 0.1)[0]:
            line = diag.stdout.readline()
            lines.append(line.decode())
            live = b'"raised"' in line and diag.poll() is None
diag.send_signal(signal.SIGTERM)
out, err = diag.communicate(timeout=60)
print(json.dumps({"live": live, "lines": lines, "rest": out.decode(), "err": err.decode(),
                  "rc": diag.returncode}))
"""


def test_diagnose_json_events_reach_a_pipe_while_it_runs(bias_log: Path) -> None:
    """`pywinch diagnose --json` in its own process on python-can's UDP multicast bus (in a
    network namespace), the bias log's frames sent in real time: the alarm's JSON record can
    be read from the pipe while the service runs, not only when it exits."""
    cmd = ["unshare", "-n", sys.executable, "-c", _DIAGNOSE_CHILD, str(bias_log)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["rc"] == 0, result["err"]
    assert result["live"], result
    records = [json.loads(x) for x in result["lines"] if x.strip()]
    raised = [r for r in records if r["event"] == "raised"]
    assert raised and "f3" in raised[0]["candidates"]
