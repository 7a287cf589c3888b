"""Frames late, not lost: a stall of every node at once (the sender's or this computer's),
one node's frames delayed, and nodes that die and never come back. The assembler counts its
timeouts in drive samples, so lateness alone never makes a sample LOST, and a dead node
never holds up the samples of the others."""

from __future__ import annotations

import pytest

from pywinch.dbc import default_dbc
from pywinch.diagnosis.assembly import LOST
from pywinch.diagnosis.residuals import GENERATORS
from tests.diagnosis_support import (
    Until,
    assert_residuals_as_in,
    drop_ids,
    healthy_frames,
    raised,
    run,
    session,
    stall,
)

DB = default_dbc()


@pytest.mark.parametrize("length", [0.02, 0.06, 0.15, 0.4, 1.0])
@pytest.mark.parametrize("catch_up", [0.0, 0.3])
def test_a_stall_of_every_node_loses_nothing_and_raises_nothing(
    length: float, catch_up: float
) -> None:
    """Stalls shorter and longer than every timeout, and longer than the drive counter's
    range (256 ms): the same samples as without the stall, bit for bit."""
    frames = list(healthy_frames())
    reference = run(frames, record=True)
    result = run(stall(frames, 5.0, length, catch_up), record=True)
    assert raised(result) == []
    stats = result.session.diag.assembler.stats
    assert (stats.samples, stats.lost, stats.invalid) == (20000, 0, 0)
    assert [w.raw for w in result.windows] == [w.raw for w in reference.windows]


def test_a_stall_in_the_live_loop_raises_nothing() -> None:
    """The same frame by frame, stepping after every frame as the live service does."""
    frames = stall(list(healthy_frames(10.0)), 5.0, 0.12, 0.1)
    live = session()
    events = []
    for t, fid, data in frames:
        events += live.push(t, fid, data)
        events += live.step()[1]
    events += live.step(flush=True)[1]
    assert [e for e in events if e.kind in ("raised", "updated")] == []
    assert live.diag.assembler.stats.invalid == 0


@pytest.mark.parametrize(
    "node", ["DrumEncoder_Position", "Bearing1_Displacement", "Depth_Payload", "Drive_Voltages"]
)
def test_a_node_that_dies_does_not_hold_up_the_diagnosis(node: str) -> None:
    """A node silent from 5 s to the end: every sample still goes out as it is completed
    (LOST for that node within its timeout), the residuals that do not need it go on."""
    frames = drop_ids(list(healthy_frames()), DB.get_message_by_name(node).frame_id, 5.0, 99.0)
    live = session(record=True)
    behind = 0
    for t, fid, data in frames:
        live.push(t, fid, data)
        if fid == 0x100 and t > 5.0:
            live.step()
            done = live.diag.assembler.samples_completed
            behind = max(behind, done - live.diag.assembler.stats.samples)
    assert behind <= 60  # the depth timeout (50 samples) plus its cycle; never the rest of the run
    windows = [w for w in live.diag.windows if w.time > 6.0]
    assert len(windows) > 250
    needing = {
        r
        for r in live.diag.residuals
        if set(GENERATORS[r].measurements) & {s.name for s in DB.get_message_by_name(node).signals}
    }
    assert needing
    assert all(set(w.suspended) == needing for w in windows)
    assert node in live.diag.assembler.lost_streams()


@pytest.mark.parametrize("node", ["DrumEncoder_Position", "Bearing1_Displacement"])
@pytest.mark.parametrize("held", [0.012, 0.05, 0.3])
def test_one_node_delayed_meets_its_own_ticks_again(node: str, held: float) -> None:
    """One node's frames held back and delivered in a burst while the others go on (shorter
    and longer than its counter's range: 16 ms for the bearing, 256 ms for the drum): the
    samples of the delay are LOST for it, no alarm, and afterwards its frames meet their
    own ticks (the residuals are the undelayed run's)."""
    frames = list(healthy_frames())
    fid = DB.get_message_by_name(node).frame_id
    t1 = 5.0 + held
    kept = [f for f in frames if not (f[1] == fid and 5.0 <= f[0] < t1)]
    at = next(k for k, f in enumerate(kept) if f[1] == fid and f[0] >= t1)
    burst = [(t1, fid, data) for t, i, data in frames if i == fid and 5.0 <= t < t1]
    result = run([*kept[:at], *burst, *kept[at:]], record=True)
    assert raised(result) == []
    assert_residuals_as_in(result, frames, after=t1 + 1.5)
    quality = result.session.diag.assembler.stats
    assert quality.lost_by_message[node] == 0  # late frames, not lost ones


def test_the_lost_quality_is_what_the_residuals_see_during_a_dead_node() -> None:
    """A dead bearing probe is LOST at the samples after it, not FILLED or HELD."""
    from pywinch.diagnosis.assembly import SampleAssembler

    fid = DB.get_message_by_name("Bearing2_Displacement").frame_id
    frames = drop_ids(list(healthy_frames(8.0)), fid, 5.0, 99.0)
    assembler = SampleAssembler(DB)
    for t, i, data in frames:
        assembler.push(t, i, data)
    block = assembler.pop()
    assert block is not None
    q = block.quality["Bearing2_Displacement"]
    assert (q[:4990] != LOST).all() and (q[5001:] == LOST).all()


def test_a_bus_gone_silent_is_reported_by_the_status_frame() -> None:
    """Every node stops (the drive powered down, the gateway still on the bus): with no
    frame to advance the clock, the live loop runs it on, and GW_Status says which sensors
    are lost, instead of "ok" for ever."""
    import can

    from pywinch.diagnosis.live import run_live

    frames = list(healthy_frames(1.0))
    channel = "pywinch-test-silent-bus"
    sender = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    observer = can.Bus(interface="virtual", channel=channel)
    service_bus = can.Bus(interface="virtual", channel=channel)
    for t, fid, data in frames:  # plant timestamps: not the wall clock's base
        sender.send(can.Message(timestamp=t, arbitration_id=fid, data=data, is_extended_id=False))
    live = session()
    status_msg = DB.get_message_by_name("GW_Status")
    sent_then: list[int] = []

    def reported() -> bool:
        # every frame taken, every sensor lost, and a GW_Status sent after that
        if not sent_then:
            if live.diag.assembler.stats.frames < len(frames):
                return False
            if len(live.diag.assembler.lost_streams()) < 7:
                return False
            sent_then.append(live.sent_count["GW_Status"])
        return live.sent_count["GW_Status"] > sent_then[0]

    try:
        # until the status says so, however late a loaded machine runs the loop
        run_live(live, service_bus, listen_only=False, should_stop=Until(reported, "lost"))
        statuses = []
        while (msg := observer.recv(timeout=0)) is not None:
            if msg.arbitration_id == status_msg.frame_id:
                statuses.append(status_msg.decode(bytes(msg.data)))
    finally:
        for bus in (sender, observer, service_bus):
            bus.shutdown()
    assert live.diag.assembler.stats.frames == len(frames)
    last = statuses[-1]
    assert isinstance(last, dict)
    assert last["gw_state"] == "degraded"
    assert last["gw_sensors_lost"] == 0b1111111  # all seven sensor messages
