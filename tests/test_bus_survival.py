"""The live service survives its bus (host part; interface down/up, ENOBUFS, a deleted
interface and floods are in tests/test_bus_survival_vcan.py, in the VM, held back on
branch bus13 until it passes).

On python-can's virtual bus what can be provoked is provoked for real: the service's bus
closed under it (the receive fails, the link reopens it), bus-off error frames, sending on
a closed bus. The frames are a simulated log's, sent with their own timestamps, so the
gap of the outage lies where the test puts it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can
import pytest

from pywinch.bus import enlarge_receive_buffer, open_bus, rx_dropped
from pywinch.dbc import default_dbc
from pywinch.diagnosis.decoder import decode_numbers
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.live import run_live
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.replay import frames_from_log
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.link import BusLink, describe

GAP = (8.3, 9.3)  # seconds of the log the bus is out; the f3 bias starts at 15 s


@pytest.fixture(scope="module")
def bias_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("logs") / "bias.log"
    done = subprocess.run(
        [sys.executable, "-m", "pywinch", "simulate", "current_sensor_bias", "-o", str(path),
         "--duration", "17"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return path


def _session() -> DiagnosisSession:
    return DiagnosisSession(default_dbc(), load_design(), load_calibration(), nominal_model())


def _send(bus: can.BusABC, frames: list[Frame]) -> None:
    for t, fid, data in frames:
        bus.send(can.Message(timestamp=t, arbitration_id=fid, data=data, is_extended_id=False))


def test_a_bus_that_fails_and_comes_back_is_an_outage_not_a_fault(bias_log: Path) -> None:
    """The service's bus fails after 8.3 s of frames (closed under it: every receive
    raises); the link reports it once, retries and reopens it; the bus comes back with the
    frames from 9.3 s on. The second of frames missed is LOST, the diagnosis restarts after
    it, no alarm until the real fault (f3 at 15 s, 5.7 s after the recovery) is raised."""
    frames = list(frames_from_log(bias_log))
    before = [f for f in frames if f[0] < GAP[0]]
    after = [f for f in frames if f[0] >= GAP[1]]
    channel = "pywinch-test-survival"
    sender = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    first = can.Bus(interface="virtual", channel=channel)
    _send(sender, before)
    lines: list[str] = []
    opened: list[can.BusABC] = []

    def reopen() -> can.BusABC:
        bus = can.Bus(interface="virtual", channel=channel)
        opened.append(bus)
        _send(sender, after)  # the bus is back, with the traffic that goes on
        return bus

    seen_last: list[bool] = []

    def fail_after_part_one(msg: can.Message) -> None:
        if msg.timestamp == before[-1][0]:
            first.shutdown()  # the "interface" goes away under the service
        elif msg.timestamp == after[-1][0]:
            seen_last.append(True)

    link = BusLink(first, reopen=reopen, report=lines.append)
    session = _session()
    try:
        run_live(
            session,
            link,
            listen_only=False,
            on_frame=fail_after_part_one,
            should_stop=lambda: bool(seen_last),
        )
    finally:
        link.shutdown()
        for bus in (sender, first, *opened):
            bus.shutdown()
    assert link.stats.outages == 1 and link.stats.reopened == 1
    assert sum(line.startswith("bus lost: receive failed") for line in lines) == 1, lines
    assert sum(line.startswith("bus back after") for line in lines) == 1, lines
    raised = [e for e in session.alarms.events if e.kind in ("raised", "updated")]
    assert raised, "the f3 bias after the outage was not detected"
    assert raised[0].time > 15.0, f"a false alarm at {raised[0].time:.3f} s"
    assert "f3" in session.diag.isolation().candidates
    status = session.status()
    assert status.bus_gaps == 1
    assert 900 <= status.gap_samples <= 1100  # the second of drive ticks the gap held
    assert "1 outage(s)" in describe(link.stats)


def test_bus_off_is_reported_degraded_and_the_gap_after_it_is_lost(bias_log: Path) -> None:
    """A bus-off error frame from the controller in the middle of a second without frames:
    GW_Status says degraded while it lasts; the frames coming back end it; no false alarm,
    the f3 bias at 15 s is raised."""
    frames = list(frames_from_log(bias_log))
    before = [f for f in frames if f[0] < GAP[0]]
    after = [f for f in frames if f[0] >= GAP[1]]
    channel = "pywinch-test-bus-off"
    sender = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    observer = can.Bus(interface="virtual", channel=channel)
    service = can.Bus(interface="virtual", channel=channel)
    _send(sender, before)
    bus_off = 0x40  # CAN_ERR_BUSOFF
    sender.send(can.Message(timestamp=8.8, arbitration_id=bus_off, is_error_frame=True, dlc=8))
    _send(sender, after)
    lines: list[str] = []
    link = BusLink(service, report=lines.append)
    session = _session()
    try:
        run_live(
            session,
            link,
            listen_only=False,
            should_stop=lambda: link.last_rx == after[-1][0],
        )
        seen = []
        while (msg := observer.recv(timeout=0)) is not None:
            seen.append(msg)
    finally:
        for bus in (sender, observer, service):
            bus.shutdown()
    assert link.stats.bus_off == 1 and link.stats.outages == 1
    assert lines[0].startswith("bus lost: bus-off"), lines
    assert lines[1].startswith("bus back after"), lines
    db = default_dbc()
    status = db.get_message_by_name("GW_Status")
    states = [
        decode_numbers(status, bytes(m.data))["gw_state"]
        for m in seen
        if m.arbitration_id == status.frame_id
    ]
    assert 2 in states, states  # degraded while bus-off
    assert states[-1] == 1  # running again
    raised = [e for e in session.alarms.events if e.kind in ("raised", "updated")]
    assert raised and raised[0].time > 15.0, [e.time for e in raised]
    assert session.status().bus_gaps == 1


def test_the_recorder_goes_on_after_the_bus_fails_and_counts_the_outage(tmp_path: Path) -> None:
    from pywinch.logs.recorder import record
    from pywinch.logs.writer import open_writer

    channel = "pywinch-test-record-survival"
    sender = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    first = can.Bus(interface="virtual", channel=channel)
    opened: list[can.BusABC] = []
    part1 = [(0.001 * k, 0x101, bytes([k % 256] * 8)) for k in range(100)]
    part2 = [(1.0 + 0.001 * k, 0x101, bytes([k % 256] * 8)) for k in range(100)]
    _send(sender, part1)

    def reopen() -> can.BusABC:
        bus = can.Bus(interface="virtual", channel=channel)
        opened.append(bus)
        _send(sender, part2)
        return bus

    link = BusLink(first, reopen=reopen)
    out = tmp_path / "bounce.log"
    written: list[int] = []

    def stop() -> bool:
        if not written and link.last_rx == part1[-1][0]:
            first.shutdown()  # the bus fails under the recorder
            written.append(1)
        return link.last_rx == part2[-1][0]

    try:
        result = record(link, open_writer(out), stop)
    finally:
        for bus in (sender, first, *opened):
            bus.shutdown()
    assert result.failure is None
    assert result.frames == 200
    assert result.bus.outages == 1 and result.bus.reopened == 1
    assert len(out.read_text().splitlines()) == 200


def test_only_socket_buses_have_a_receive_queue_to_enlarge_or_count() -> None:
    bus = open_bus("virtual", "pywinch-test-no-socket")
    try:
        assert enlarge_receive_buffer(bus) is None
        assert rx_dropped(bus) is None
    finally:
        bus.shutdown()
