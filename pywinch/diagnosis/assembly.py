"""Sample assembly: frames from several CAN nodes → time-aligned samples of the measurements.

The drive sends its currents, voltages and rotor angle once per drive tick with one shared
rolling counter: a drive tick is one sample. The drum encoder and the bearing probes send at
the same rate with counters of their own; they are queued and matched to the drive's samples
in order, the counters telling lost frames (the gap is filled by holding the last value, with
quality FILLED), duplicates and reordered frames (dropped and counted as invalid). The depth
sensor sends every 10 ms: its value at a sample is interpolated linearly in time between the
frames around it, so a sample waits for the next depth frame. A stream silent for longer than
its timeout (derived from its cycle time) is LOST: its value is held with that quality and
the residuals that need it are suspended by the pipeline.

The timeout is counted in drive samples, not in timestamp seconds: a stream is LOST at a
sample when the drive has gone on for more than the timeout's worth of ticks without it.
Frames that all arrive late together (a stalled gateway computer, a bus that delivered a
burst) are then late, not lost, and nothing waits for ever on a node that died.

Nothing is silently mixed in: every value carries a quality per sample.

Each sensor message is a stream object that owns its state and its transitions (counting,
a comeback after a silence, resynchronisation to its own tick, stale frames: streams.py);
``SampleAssembler`` routes the frames to them and emits the samples in order.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from cantools.database.can import Database, Message

from pywinch.contract import Message as BusMessage
from pywinch.dbc import cycle_time_s
from pywinch.diagnosis.streams import (
    FILLED,
    FRESH,
    HELD,
    LOST,
    AssemblerStats,
    _DepthStream,
    _DriveMember,
    _DriveTicks,
    _QueuedStream,
    _Ready,
    _Stream,
)

__all__ = [
    "FILLED",
    "FRESH",
    "HELD",
    "LOST",
    "AssemblerStats",
    "Block",
    "SampleAssembler",
    "SampleQuality",
    "SensorEvent",
    "StreamStatus",
    "measurement_streams",
]

BoolArray = npt.NDArray[np.bool_]

DRIVE_GROUP: tuple[str, ...] = (
    BusMessage.DRIVE_CURRENTS,
    BusMessage.DRIVE_VOLTAGES,
    BusMessage.DRIVE_ROTOR_ENCODER,
)
SAME_RATE: tuple[str, ...] = (
    BusMessage.DRUM_ENCODER_POSITION,
    BusMessage.BEARING1_DISPLACEMENT,
    BusMessage.BEARING2_DISPLACEMENT,
)
SLOW: tuple[str, ...] = (BusMessage.DEPTH_PAYLOAD,)


@dataclass
class Block:
    """Consecutive samples: times, raw payloads per message, slow signals, qualities."""

    time: npt.NDArray[np.float64]
    payloads: dict[str, npt.NDArray[np.uint64]]
    slow: dict[str, npt.NDArray[np.float64]]
    quality: dict[str, npt.NDArray[np.uint8]]

    def __len__(self) -> int:
        return len(self.time)


def block_slice(block: Block, a: int, b: int) -> Block:
    """Samples ``a`` to ``b`` of a block."""
    return Block(
        time=block.time[a:b],
        payloads={n: v[a:b] for n, v in block.payloads.items()},
        slow={n: v[a:b] for n, v in block.slow.items()},
        quality={n: v[a:b] for n, v in block.quality.items()},
    )


@dataclass(frozen=True)
class SensorEvent:
    """A sensor message became LOST (silent past its timeout) or came back, stamped with the
    time of the first sample either way."""

    time: float
    stream: str
    lost: bool


@dataclass(frozen=True)
class SampleQuality:
    """What the qualities of a run of samples say of each stream."""

    lost: frozenset[str]  # streams LOST over the run
    filled: Mapping[str, BoolArray]  # streams with FILLED (or LOST) samples: where


class StreamStatus:
    """Which sensor streams the samples have LOST, and the moments they are lost and back.

    Fed runs of samples over which every stream is LOST throughout or nowhere (the pipeline
    splits its blocks there), so that a stream's status changes at the same sample whatever
    the block sizes.
    """

    def __init__(self) -> None:
        self.lost: set[str] = set()
        self.events: list[SensorEvent] = []

    def update(self, part: Block) -> SampleQuality:
        """The run's quality summary; a ``SensorEvent`` for every stream lost or back."""
        lost_now: set[str] = set()
        filled: dict[str, BoolArray] = {}
        for stream, q in part.quality.items():  # uniform LOST over the run
            if q[0] == LOST:
                lost_now.add(stream)
                if stream not in self.lost:
                    self.lost.add(stream)
                    self.events.append(SensorEvent(float(part.time[0]), stream, True))
            elif stream in self.lost:
                self.lost.discard(stream)
                self.events.append(SensorEvent(float(part.time[0]), stream, False))
            if q.max() >= FILLED:
                filled[stream] = q >= FILLED
        return SampleQuality(frozenset(lost_now), filled)


def measurement_streams(db: Database) -> dict[str, str]:
    """Every measurement of the sensor messages (counters left out) → its message."""
    out: dict[str, str] = {}
    for name in (*DRIVE_GROUP, *SAME_RATE, *SLOW):
        for sig in db.get_message_by_name(name).signals:
            if not sig.name.endswith("_counter"):
                out[sig.name] = name
    return out


def stream_timeout(cycle: float, counter_bits: int) -> float:
    """Silence after which a stream is LOST: 5 cycles (at least 10 ms), but less than half
    the counter's range, so that a gap the counter shows is never ambiguous (4-bit
    counters: 7 cycles)."""
    return min(max(5 * cycle, 0.010), ((1 << counter_bits) // 2 - 1) * cycle)


def _counter_layout(message: Message) -> tuple[int, int]:
    for sig in message.signals:
        if sig.name.endswith("_counter"):
            if sig.byte_order != "little_endian":
                raise ValueError(f"{message.name}.{sig.name}: counter must be little-endian")
            return sig.start, sig.length
    raise ValueError(f"{message.name}: no rolling counter signal (*_counter)")


class SampleAssembler:
    """Frames in (``push``), aligned samples out (``pop``)."""

    def __init__(self, db: Database, time_scale: float = 1.0) -> None:
        """``time_scale``: plant seconds per second of the frames' timestamps (a plant run
        at a fifth of real time: 0.2); the timeouts stretch by its inverse."""
        if not time_scale > 0:
            raise ValueError("time_scale must be > 0")
        self.db = db
        self.dt = cycle_time_s(db.get_message_by_name(DRIVE_GROUP[0])) or 0.001
        self.stats = AssemblerStats(
            lost_by_message=dict.fromkeys((*DRIVE_GROUP, *SAME_RATE, *SLOW), 0)
        )
        self._time_scale = time_scale
        self._build_streams()
        self._ready: deque[_Ready] = deque()  # completed drive samples not yet emitted
        self._completed = 0  # drive samples completed so far (the next sample's index)
        self._now = 0.0
        self._t0: float | None = None
        self._segment_t0: float | None = None  # the first frame of the current segment
        self._out_time: list[float] = []
        self._out_payload: dict[str, list[int]] = {n: [] for n in (*DRIVE_GROUP, *SAME_RATE)}
        self._out_slow: dict[str, list[float]] = {}
        self._out_quality: dict[str, list[int]] = {n: [] for n in self.streams}
        self._link_outputs()

    def _build_streams(self) -> None:
        """The stream objects, fresh (at the start and at every segment boundary)."""
        time_scale = self._time_scale
        self.streams: dict[str, _Stream] = {}
        self.by_id: dict[int, _Stream] = {}
        kinds: dict[str, type[_Stream]] = dict.fromkeys(DRIVE_GROUP, _DriveMember)
        kinds |= dict.fromkeys(SAME_RATE, _QueuedStream) | dict.fromkeys(SLOW, _DepthStream)
        for name, kind in kinds.items():
            msg = self.db.get_message_by_name(name)
            start, bits = _counter_layout(msg)
            cycle = cycle_time_s(msg)
            if cycle is None:
                raise ValueError(f"{name}: the DBC gives it no GenMsgCycleTime")
            timeout = stream_timeout(cycle, bits)
            stream = kind(
                msg,
                start,
                bits,
                timeout=timeout / time_scale,
                cycle=cycle / time_scale,
                timeout_ticks=round(timeout / self.dt),
                stats=self.stats,
            )
            self.streams[name] = stream
            self.by_id[msg.frame_id] = stream
        self._drive = _DriveTicks(
            [s for s in self.streams.values() if isinstance(s, _DriveMember)], self.dt
        )
        self._queued = [s for s in self.streams.values() if isinstance(s, _QueuedStream)]
        depth = self.streams[SLOW[0]]
        assert isinstance(depth, _DepthStream)
        depth.ticks_per_frame = (cycle_time_s(depth.message) or self.dt) / self.dt
        self._depth = depth

    def _link_outputs(self) -> None:
        # per same-rate stream: (stream, its output payloads, its output qualities)
        self._same_out = [
            (s, self._out_payload[s.name], self._out_quality[s.name]) for s in self._queued
        ]
        self._slow_quality = self._out_quality[SLOW[0]]

    # ---- input -------------------------------------------------------------------------
    def push(self, timestamp: float, frame_id: int, data: bytes | bytearray) -> None:
        """Take one received frame and emit the samples it completes.

        Samples are emitted as frames arrive (not when ``pop`` is called), so every decision
        that depends on the clock — is a stream silent past its timeout? — is taken at the
        same frame live and offline, whatever the caller's chunking."""
        self.stats.frames += 1
        if self._t0 is None:
            self._t0 = timestamp
        if self._segment_t0 is None:
            self._segment_t0 = timestamp
            self._now = timestamp
        self._now = max(self._now, timestamp)
        stream = self.by_id.get(frame_id)
        if stream is None:
            self.stats.foreign += 1
            return
        if len(data) != stream.message.length:
            stream.invalid("wrong_length")
            return
        payload = int.from_bytes(bytes(data).ljust(8, b"\0"), "little")
        counter = stream.counter(payload)
        if isinstance(stream, _DriveMember):
            drive = self._drive
            done = drive.arrive(
                stream, counter, payload, timestamp, self._completed, self._now, self._segment_t0
            )
            if done:
                self._completed = drive.complete(counter, self._completed, self._now, self._ready)
            # every drive frame is the member's last heard, a duplicate too
            stream.last_payload = payload
            stream.last_time = timestamp
        elif isinstance(stream, _QueuedStream | _DepthStream):
            stream.arrive(counter, payload, timestamp, self._completed, self._now, self._segment_t0)
        if self._ready:
            self._emit_ready(False)

    # ---- output ------------------------------------------------------------------------
    def _emit_ready(self, flush: bool) -> None:
        while self._ready:
            k, t, values, restart = self._ready[0]
            if restart:
                # The first sample (or the first after a drive outage): same-rate frames
                # queued from earlier ticks have no drive sample; drop them, so that the k-th
                # frame of each stream meets the k-th drive sample from here on.
                for s in self._queued:
                    s.drop_before(t - 0.5 * self.dt)
            same: dict[str, tuple[int, int]] = {}
            for s in self._queued:
                if s.queue:
                    continue  # frames queued before any outage meet their samples first
                held = s.unqueued(k, self._completed, flush)
                if held is None:
                    return  # wait for this stream's frame of the tick
                same[s.name] = held
            slow = self._depth.value_at(k, self._completed)
            if slow is None:
                if not flush:
                    return
                p = self._depth.last_payload
                slow = (p, p, 0.0, HELD)
            self._ready.popleft()
            self._out_time.append(t)
            for name, (payload, quality) in values.items():
                self._out_payload[name].append(payload)
                self._out_quality[name].append(quality)
            for s, payloads, qualities in self._same_out:
                if s.queue:  # its frame of this tick (or a rejoin that landed here)
                    payload, quality, _ = s.queue.popleft()
                else:
                    payload, quality = same[s.name]
                    if quality == LOST:
                        s.missed()
                payloads.append(payload)
                qualities.append(quality)
            p0, p1, w, q = slow
            a_values, b_values = self._depth.decoded(p0), self._depth.decoded(p1)
            for name, a in a_values.items():
                b = b_values[name]
                self._out_slow.setdefault(name, []).append(a + w * (b - a))
            self._slow_quality.append(q)
            self.stats.samples += 1

    def pop(self, flush: bool = False) -> Block | None:
        """The samples completed since the last call (None if none); ``flush`` at the end."""
        if flush:
            self._emit_ready(True)
        if not self._out_time:
            return None
        block = Block(
            time=np.array(self._out_time, dtype=np.float64),
            payloads={n: np.array(v, dtype=np.uint64) for n, v in self._out_payload.items()},
            slow={n: np.array(v, dtype=np.float64) for n, v in self._out_slow.items()},
            quality={n: np.array(v, dtype=np.uint8) for n, v in self._out_quality.items()},
        )
        self._out_time.clear()
        for lst in self._out_payload.values():
            lst.clear()
        for lst2 in self._out_slow.values():
            lst2.clear()
        for lst3 in self._out_quality.values():
            lst3.clear()
        return block

    def advance(self, now: float) -> None:
        """The clock goes on without frames (live, nothing received): the sensor-lost
        status sees a bus gone silent. Samples do not depend on it."""
        if self._t0 is not None:
            self._now = max(self._now, now)

    @property
    def samples_completed(self) -> int:
        """Drive samples completed so far (the index the next one will have)."""
        return self._completed

    @property
    def first_time(self) -> float | None:
        """The first frame's timestamp (None before any)."""
        return self._t0

    @property
    def now(self) -> float:
        """The frames' clock: the latest timestamp (or ``advance``)."""
        return self._now

    def lost_streams(self) -> list[str]:
        """Sensor messages silent past their timeout now."""
        t0 = self._segment_t0
        return [n for n, s in self.streams.items() if s.silent(self._now, t0)]

    # ---- discontinuities (the integrity stage's verdicts) ----------------------------------
    def new_segment(self) -> None:
        """A discontinuity of the whole bus (integrity.py): the samples waiting are emitted
        as they are (as at the end of a log), and every stream counts afresh from the next
        frame, as at the start; the sample indices go on. Nothing of the gap is emitted."""
        self._emit_ready(True)
        self._build_streams()
        for s in self.streams.values():
            s.heard_index = self._completed - 1
        self._depth.origin = self._completed
        self._link_outputs()
        self._segment_t0 = None

    def restart_stream(self, frame_id: int) -> None:
        """A counter jump the time does not explain (integrity.py): the stream counts
        afresh, as back after an outage, and rejoins at its own tick."""
        stream = self.by_id.get(frame_id)
        if isinstance(stream, _QueuedStream):
            stream.next_counter = None
            stream.resync(self._completed)
        elif isinstance(stream, _DepthStream):
            stream.next_counter = None
        elif isinstance(stream, _DriveMember):
            self._drive.restart(self._completed)
