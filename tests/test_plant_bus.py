"""The virtual winch as a CAN node, on the host: python-can's virtual bus, udp_multicast in a
network namespace, the node's command / fault / alarm handling, fuzzing, ``pywinch simulate``.

Frames are decoded here with cantools from the DBC (independently of the generated C codec
the node packs with). Counts are exact where the transport cannot lose frames (virtual bus,
logs); no assertion depends on timing.
"""

from __future__ import annotations

import io
import itertools
import json
import subprocess
import sys
import threading
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pywinch import _core
from pywinch.cli.main import main
from pywinch.dbc import default_dbc
from pywinch.hil import HostOptions, build_node, serve
from pywinch.plant import Scenario

from .conftest import REPO

DB = default_dbc()
_PLANT_NODES = {"Drive", "DrumEncoder", "BearingSensor1", "BearingSensor2", "DepthSensor"}
SENSOR_PERIOD_TICKS = {  # from the DBC's GenMsgCycleTime at the 1 ms tick
    m.name: int(m.cycle_time or 0)
    for m in DB.messages
    if m.senders and m.senders[0] in _PLANT_NODES and m.send_type == "Cyclic"
} | {"HIL_PlantStats": 100}
DRIVE_SAMPLE = ("Drive_Currents", "Drive_Voltages", "Drive_RotorEncoder")
PYWINCH = [sys.executable, "-m", "pywinch"]


def _hold() -> Scenario:
    return Scenario(name="hold", profile={"kind": "hold"}, noise=False)


def _frame(name: str, **signals: float) -> tuple[int, bytes]:
    message = DB.get_message_by_name(name)
    return message.frame_id, message.encode(signals, strict=True)


def _decode(ident: int, data: bytes) -> dict[str, Any]:
    decoded = DB.get_message_by_frame_id(ident).decode(data, decode_choices=False)
    assert isinstance(decoded, dict)
    return dict(decoded)


def _decode_all(frames: Iterable[tuple[int, bytes]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for ident, data in frames:
        message = DB.get_message_by_frame_id(ident)
        decoded = message.decode(data, decode_choices=False)
        assert isinstance(decoded, dict)
        out.setdefault(message.name, []).append(decoded)
    return out


def _check_counts(counts: dict[str, int], ticks: int) -> None:
    for name, period in SENSOR_PERIOD_TICKS.items():
        assert counts.get(name, 0) == ticks // period, name


def _check_counters(decoded: dict[str, list[dict[str, Any]]]) -> None:
    for name, rows in decoded.items():
        message = DB.get_message_by_name(name)
        counter = [s for s in message.signals if s.name.endswith("_counter")]
        if not counter:
            continue
        sig = counter[0]
        modulus = int(sig.maximum or 0) + 1
        values = [int(r[sig.name]) for r in rows]
        assert values[0] == 0, name
        gaps = [k for k in range(1, len(values)) if values[k] != (values[k - 1] + 1) % modulus]
        assert gaps == [], f"{name}: counter gaps at {gaps[:5]}"
    # The three drive frames of one tick carry the same sample counter.
    prefixes = ("currents", "voltages", "rotor")
    per_frame = [
        [int(r[f"{p}_counter"]) for r in decoded[n]]
        for n, p in zip(DRIVE_SAMPLE, prefixes, strict=True)
    ]
    assert per_frame[0] == per_frame[1] == per_frame[2]


def _check_plausible(decoded: dict[str, list[dict[str, Any]]]) -> None:
    for row in decoded["Depth_Payload"]:
        assert 1.5 <= row["z_pl"] <= 10.5  # the default profile works between 5 m and 10 m
    for row in decoded["Drive_Currents"]:
        assert abs(row["i_a"] + row["i_b"] + row["i_c"]) < 0.05  # r7 on a healthy plant
        assert max(abs(row["i_a"]), abs(row["i_b"]), abs(row["i_c"])) < 10.0
    for row in decoded["Bearing1_Displacement"] + decoded["Bearing2_Displacement"]:
        assert all(abs(v) < 50.0 for k, v in row.items() if not k.endswith("counter"))
    states = {int(r["drive_state"]) for r in decoded["Drive_Status"]}
    assert states == {2}  # running
    masses = {round(r["drive_payload_mass"], 2) for r in decoded["Drive_Status"]}
    assert masses == {20.0}


class _BusRun:
    """`serve` on a virtual bus in a thread, with a second bus in this thread as the peer."""

    def __init__(self, node: _core.PlantNode, channel: str, duration: float) -> None:
        self.node = node
        self.plant_bus = can.Bus(interface="virtual", channel=channel)
        self.peer = can.Bus(interface="virtual", channel=channel)
        self.status: int | None = None
        self.received: list[can.Message] = []
        self.log = io.StringIO()
        opts = HostOptions(time_scale=1.0, duration=duration)
        self.thread = threading.Thread(target=self._serve, args=(opts,))

    def _serve(self, opts: HostOptions) -> None:
        self.status = serve(self.plant_bus, self.node, opts, log=self.log)

    def __enter__(self) -> _BusRun:
        self.thread.start()
        return self

    def recv_until(self, predicate: Any, limit: int = 100_000) -> None:
        """Receive until ``predicate(msg)`` is true for a received frame."""
        for _ in range(limit):
            msg = self.peer.recv(timeout=30.0)
            assert msg is not None, "the plant stopped sending"
            self.received.append(msg)
            if predicate(msg):
                return
        raise AssertionError("predicate never true")

    def send(self, ident: int, data: bytes) -> None:
        self.peer.send(can.Message(arbitration_id=ident, is_extended_id=False, data=data))

    def __exit__(self, *exc: object) -> None:
        self.thread.join(timeout=120.0)
        while (msg := self.peer.recv(timeout=0.0)) is not None:
            self.received.append(msg)
        self.plant_bus.shutdown()
        self.peer.shutdown()

    def frames(self) -> list[tuple[int, bytes]]:
        return [(m.arbitration_id, bytes(m.data)) for m in self.received]


def test_plant_on_virtual_bus_sends_every_message_at_its_cycle_time() -> None:
    node = build_node(Scenario(name="default"))
    with _BusRun(node, "plant-cycle", duration=1.0) as run:
        pass
    assert run.status == 0
    frames = run.frames()
    counts = Counter(DB.get_message_by_frame_id(i).name for i, _ in frames)
    _check_counts(counts, ticks=1000)
    decoded = _decode_all(frames)
    _check_counters(decoded)
    _check_plausible(decoded)
    stats = node.stats()
    assert stats["ticks"] == 1000
    assert stats["frames_sent"] == len(frames)
    assert stats["send_errors"] == 0
    assert stats["sent_per_message"] == dict(counts)
    # The statistics pages in turn, the last page-1 frame knowing the ticks before it.
    pages = [int(r["stats_page"]) for r in decoded["HIL_PlantStats"]]
    assert pages == [k % 7 for k in range(10)]
    tick_pages = [r for r in decoded["HIL_PlantStats"] if int(r["stats_page"]) == 1]
    assert [int(r["stats_ticks"]) for r in tick_pages] == [200, 900]


def _depths(frames: Iterable[can.Message]) -> list[float]:
    depth_id = DB.get_message_by_name("Depth_Payload").frame_id
    return [
        float(_decode(depth_id, bytes(m.data))["z_pl"])
        for m in frames
        if m.arbitration_id == depth_id
    ]


@pytest.mark.parametrize("allowed", [True, False])
def test_fault_injection_frame_on_the_bus(allowed: bool) -> None:
    node = build_node(_hold(), allow_fault_injection=allowed)
    ident, data = _frame(
        "HIL_FaultInject", fi_fault=12, fi_mode=1, fi_shape=0, fi_value=1.0,
        fi_onset_delay=0.0, fi_ramp_time=0.0,
    )  # fmt: skip
    depth_id = DB.get_message_by_name("Depth_Payload").frame_id
    with _BusRun(node, f"plant-fi-{allowed}", duration=1.0) as run:
        run.recv_until(lambda m: m.arbitration_id == depth_id)
        run.recv_until(lambda m: m.arbitration_id == depth_id)
        n_before = len(run.received)
        run.send(ident, data)
    before = _depths(run.received[:n_before])
    after = _depths(run.received[n_before:])[-5:]
    stats = node.stats()
    assert stats["rx_frames"] == 1
    if allowed:
        assert all(a == pytest.approx(before[-1] + 1.0, abs=1e-3) for a in after)
        assert stats["rx_by_result"]["accepted"] == 1
        assert node.active_faults == 1 << 11
    else:
        assert all(a == pytest.approx(before[-1], abs=1e-5) for a in after)
        assert stats["rx_by_result"]["fault injection not allowed"] == 1
        assert stats["rx_ignored"] == 1
        assert node.active_faults == 0


def _run_ticks(node: _core.PlantNode, n: int) -> list[tuple[int, bytes]]:
    out: list[tuple[int, bytes]] = []
    for _ in range(n):
        out += [(i, d) for i, _e, d in node.tick()]
    return out


def _status(frames: list[tuple[int, bytes]]) -> list[dict[str, Any]]:
    return _decode_all(f for f in frames if f[0] == 0x300).get("Drive_Status", [])


def test_commands_run_stop_and_duplicates() -> None:
    node = _core.PlantNode({}, 0, False, {"kind": "hold"}, [], allow_commands=True)
    _run_ticks(node, 200)
    run = _frame("HIL_Command", cmd_run=1, cmd_profile=2, cmd_counter=1, cmd_speed_setpoint=0.5,
                 cmd_depth_setpoint=0.0, cmd_payload_mass=0.0)  # fmt: skip
    assert node.handle_frame(run[0], False, run[1]) == "accepted"
    assert node.handle_frame(run[0], False, run[1]) == "duplicate"
    frames = _run_ticks(node, 2000)
    status = _status(frames)
    assert status[-1]["drive_profile"] == 2 and status[-1]["drive_state"] == 2
    assert status[-1]["drive_speed_setpoint"] == pytest.approx(0.5)
    stop = _frame("HIL_Command", cmd_run=0, cmd_profile=2, cmd_counter=2, cmd_speed_setpoint=0.0,
                  cmd_depth_setpoint=0.0, cmd_payload_mass=0.0)  # fmt: skip
    assert node.handle_frame(stop[0], False, stop[1]) == "accepted"
    frames = _run_ticks(node, 4000)
    status = _status(frames)
    states = [int(s["drive_state"]) for s in status]
    assert states[0] == 3 and states[-1] == 1  # stopping, then stopped
    assert states == sorted(states, reverse=True)
    speeds = [s["drive_speed_setpoint"] for s in status]
    assert speeds[-1] == 0.0 and all(0.0 <= v <= 0.5 for v in speeds)
    # The depth reference ramps down smoothly: no step between 100 ms samples beyond the speed.
    depths = [s["drive_depth_setpoint"] for s in status]
    steps = [b - a for a, b in itertools.pairwise(depths)]
    assert all(-0.01 <= d <= 0.06 for d in steps)
    assert node.state == "stopped" and status[-1]["drive_profile"] == 0
    stats = node.stats()
    assert stats["rx_by_result"]["duplicate"] == 1


@pytest.mark.parametrize("stop_on_alarm", [True, False])
def test_gateway_alarm(stop_on_alarm: bool) -> None:
    node = _core.PlantNode({}, 0, False, {"kind": "lower_hoist"}, [], False, stop_on_alarm)
    _run_ticks(node, 5000)  # in the lowering move
    node.take_events()
    alarm = _frame("GW_Alarm", alarm_counter=0, alarm_latched=1, alarm_acknowledged=0,
                   alarm_severity=2, alarm_isolation=1, alarm_candidates=1 << 4,
                   alarm_cusum_exceeded=1, alarm_residuals_fired=1, alarm_held=0,
                   alarm_ack_storm=0, alarm_acks_refused=0)  # fmt: skip
    for _ in range(3):
        assert node.handle_frame(alarm[0], False, alarm[1]) == "accepted"
        _run_ticks(node, 100)
    events = [text for _t, _w, text in node.take_events()]
    assert sum("GW_Alarm: latched" in e and "f5" in e for e in events) == 1  # logged on change
    status = _status(_run_ticks(node, 5000))
    if stop_on_alarm:
        assert node.state == "fault_stop" and node.alarm_stop
        assert status[-1]["drive_state"] == 4 and status[-1]["drive_alarm_stop"] == 1
        assert status[-1]["drive_speed_setpoint"] == 0.0
    else:
        assert node.state == "running" and not node.alarm_stop
        assert status[-1]["drive_alarm_stop"] == 0


def test_out_of_range_wrong_length_unknown_and_not_for_the_plant() -> None:
    node = _core.PlantNode({}, 0, False, {}, [], True, False)
    bad_run = bytes([0x03, 0, 0, 0, 0, 0, 0, 0])  # cmd_run = 3 is outside 0..2
    assert node.handle_frame(0x010, False, bad_run) == "out of range"
    assert node.handle_frame(0x010, False, b"\x01") == "wrong length"
    assert node.handle_frame(0x555, False, b"") == "unknown id"
    assert node.handle_frame(0x010, True, bad_run) == "unknown id"  # 29-bit 0x10 is not ours
    nan = _core.codec_pack("HIL_FaultInject", {"fi_fault": 3, "fi_mode": 1})[:1] + bytes(
        [0, 0, 0xC0, 0x7F, 0, 0, 0]
    )  # fi_value = NaN
    assert node.handle_frame(0x400, False, nan) == "out of range"
    gw = _frame("GW_Status", gw_counter=0, gw_state=1, gw_sensors_lost=0,
                gw_residuals_suspended=0, gw_frames_lost=0, gw_frames_invalid=0)  # fmt: skip
    assert node.handle_frame(gw[0], False, gw[1]) == "not for the plant"
    # A parameter fault outside the parameter's domain: in range for the DBC, refused.
    neg = _frame("HIL_FaultInject", fi_fault=1, fi_mode=3, fi_shape=0, fi_value=-5.0,
                 fi_onset_delay=0.0, fi_ramp_time=0.0)  # fmt: skip
    assert node.handle_frame(neg[0], False, neg[1]) == "rejected by the plant"
    stats = node.stats()
    assert stats["rx_frames"] == 7
    assert stats["rx_ignored"] == 6


@settings(max_examples=300, deadline=None)
@given(
    frames=st.lists(
        st.tuples(
            st.sampled_from([0x010, 0x020, 0x021, 0x100, 0x300, 0x400, 0x7F0])
            | st.integers(0, 0x7FF),
            st.booleans(),
            st.binary(min_size=0, max_size=64),
        ),
        max_size=20,
    )
)
def test_fuzzed_frames_never_break_the_schedule(frames: list[tuple[int, bool, bytes]]) -> None:
    node = _core.PlantNode({}, 1, True, {"kind": "hold"}, [], True, True)
    ticks = 0
    for ident, ext, data in frames:
        result = node.handle_frame(ident, ext, data)
        assert isinstance(result, str)
        sent = node.tick()
        ticks += 1
        # Every tick still carries the six 1 kHz sensor frames.
        assert [i for i, _e, _d in sent][:6] == [0x100, 0x101, 0x102, 0x110, 0x120, 0x121]
    stats = node.stats()
    assert stats["rx_frames"] == len(frames)
    assert sum(stats["rx_by_result"].values()) == len(frames)
    assert stats["ticks"] == ticks


def test_simulate_log_counts_faults_and_decoding(tmp_path: Path) -> None:
    out = tmp_path / "run.log"
    assert main(["simulate", "current_sensor_bias", "-o", str(out), "--duration", "16"]) == 0
    messages = list(can.LogReader(str(out)))
    counts = Counter(DB.get_message_by_frame_id(m.arbitration_id).name for m in messages)
    assert counts.pop("HIL_FaultInject") == 1
    _check_counts(counts, ticks=16_000)
    fi = next(m for m in messages if m.arbitration_id == 0x400)
    assert fi.timestamp == pytest.approx(15.0)
    values = _decode(0x400, bytes(fi.data))
    assert values["fi_fault"] == 3 and values["fi_mode"] == 1
    assert values["fi_value"] == pytest.approx(0.05, rel=1e-6)
    decoded = _decode_all(
        (m.arbitration_id, bytes(m.data)) for m in messages if m.arbitration_id != 0x400
    )
    _check_counters(decoded)
    # The same frames as the node stepped tick by tick (the real-time hosts' path).
    node = build_node(Scenario(name="x", seed=5, profile={"kind": "lower_hoist"}))
    stepped = _run_ticks(node, 200)
    logged = [(m.arbitration_id, bytes(m.data)) for m in messages[: len(stepped)]]
    assert [f for f in logged if f[0] != 0x7F0] == [f for f in stepped if f[0] != 0x7F0]
    # Refuses to overwrite; ASC and BLF hold the same frames.
    assert main(["simulate", "healthy", "-o", str(out), "--duration", "0.1"]) == 2
    for suffix in (".asc", ".blf"):
        other = tmp_path / f"run{suffix}"
        assert main(["simulate", "current_sensor_bias", "-o", str(other), "--duration", "0.2"]) == 0
        again = [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(other))]
        first = [(m.arbitration_id, bytes(m.data)) for m in messages[: len(again)]]
        assert [f for f in again if f[0] != 0x7F0] == [f for f in first if f[0] != 0x7F0]


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nbogus = 1\n')
    assert main(["plant", "-i", "virtual", "-c", "x", "--scenario", str(bad)]) == 2
    assert "unknown key(s) bogus" in capsys.readouterr().err
    assert main(["plant", "-i", "virtual", "-c", "x", "--time-scale", "-1"]) == 2
    assert main(["simulate", "healthy", "-o", str(tmp_path / "x.txt2")]) == 2
    assert "unknown log format" in capsys.readouterr().err


_UDP_CHILD = r"""
import json, subprocess, sys
from collections import Counter
import can
subprocess.run("ip link set lo up && ip link set lo multicast on && "
               "ip route add 224.0.0.0/4 dev lo", shell=True, check=True)
group = "239.74.163.2"
rx = can.Bus(interface="udp_multicast", channel=group)
plant = subprocess.Popen(sys.argv[1:] + ["-i", "udp_multicast", "-c", group],
                         stdout=subprocess.PIPE, text=True)
frames = []
while plant.poll() is None:
    m = rx.recv(timeout=0.2)
    if m is not None:
        frames.append([m.arbitration_id, bytes(m.data).hex()])
while (m := rx.recv(timeout=0.5)) is not None:
    frames.append([m.arbitration_id, bytes(m.data).hex()])
rx.shutdown()
summary = json.loads(plant.stdout.read().strip().splitlines()[-1])
print(json.dumps({"rc": plant.returncode, "frames": frames, "summary": summary}))
"""


def test_pywinch_plant_over_udp_multicast_in_a_network_namespace() -> None:
    cmd = ["unshare", "-n", sys.executable, "-c", _UDP_CHILD, *PYWINCH, "plant",
           "--duration", "1", "--json"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["rc"] == 0
    frames = [(i, bytes.fromhex(d)) for i, d in result["frames"]]
    counts = Counter(DB.get_message_by_frame_id(i).name for i, _ in frames)
    # Multicast on loopback does not drop at this rate; each message at its cycle time.
    _check_counts(counts, ticks=1000)
    _check_counters(_decode_all(frames))
    assert result["summary"]["ticks"] == 1000
    assert result["summary"]["frames_sent"] == len(frames)


def test_the_tick_loop_asks_for_a_tight_timer_slack() -> None:
    """The thread that runs the tick loop has 1 ns of timer slack, not the kernel's default
    50 µs (which showed as 50 µs more wake-up lateness at p50)."""
    import ctypes

    from pywinch.hil import tight_timer_slack as _tight_timer_slack

    libc = ctypes.CDLL(None, use_errno=True)
    seen: list[int] = []

    def loop_thread() -> None:
        _tight_timer_slack()
        seen.append(libc.prctl(30, 0, 0, 0, 0))  # PR_GET_TIMERSLACK

    thread = threading.Thread(target=loop_thread)
    thread.start()
    thread.join()
    assert seen == [1]
    assert libc.prctl(30, 0, 0, 0, 0) != 1  # per thread: this one keeps its own


def test_simulate_log_decodes_to_the_plant_recording(tmp_path: Path) -> None:
    """`pywinch simulate` → candump log → cantools decode gives, for every sensor frame,
    the measurements `pywinch.plant.simulate` records for the same scenario and seed (the
    recording is already quantised to the DBC's resolution), fault onset included."""
    from pywinch.plant import MEASUREMENTS, simulate

    out = tmp_path / "run.log"
    assert main(["simulate", "current_sensor_bias", "-o", str(out), "--duration", "15.5"]) == 0
    recording = simulate("current_sensor_bias", duration=15.5)
    tick = float(recording.time[1] - recording.time[0])
    index = {round(float(t) / tick): k for k, t in enumerate(recording.time)}
    compared = Counter[str]()
    for m in can.LogReader(str(out)):
        msg = DB.get_message_by_frame_id(m.arbitration_id)
        if not any(s.name in MEASUREMENTS for s in msg.signals):
            continue
        k = index[round(m.timestamp / tick)]
        decoded = msg.decode(bytes(m.data))
        assert isinstance(decoded, dict)
        for name, value in decoded.items():
            if name in MEASUREMENTS:
                assert isinstance(value, int | float)
                expected = recording.measurement(name)[k]
                assert value == pytest.approx(expected, rel=1e-12, abs=1e-9), (m, name)
                compared[name] += 1
    assert set(compared) == set(MEASUREMENTS)
    assert compared["i_a"] == 15_500 and compared["z_pl"] == 1_550
