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
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from cantools.database.can import Database, Message

from pywinch.dbc import cycle_time_s
from pywinch.diagnosis.decoder import decode_numbers

__all__ = ["FILLED", "FRESH", "HELD", "LOST", "AssemblerStats", "Block", "SampleAssembler"]

FRESH, HELD, FILLED, LOST = 0, 1, 2, 3

DRIVE_GROUP = ("Drive_Currents", "Drive_Voltages", "Drive_RotorEncoder")
SAME_RATE = ("DrumEncoder_Position", "Bearing1_Displacement", "Bearing2_Displacement")
SLOW = ("Depth_Payload",)


@dataclass
class AssemblerStats:
    """Counts of what the assembler saw, for GW_Status and the summary."""

    frames: int = 0
    foreign: int = 0  # identifiers that are not sensor messages (commands, alarms, …)
    invalid: int = 0  # wrong length, duplicated or reordered
    lost: int = 0  # missing according to the counters
    late: int = 0  # same-rate frames missing at the end of a log (flush)
    samples: int = 0
    lost_by_message: dict[str, int] = field(default_factory=dict)
    # wrong_length; out_of_order (duplicated or reordered); stale (queued from ticks before a
    # restart of the drive's samples, which have no sample to meet)
    invalid_by_reason: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(("wrong_length", "out_of_order", "stale"), 0)
    )


@dataclass
class Block:
    """Consecutive samples: times, raw payloads per message, slow signals, qualities."""

    time: npt.NDArray[np.float64]
    payloads: dict[str, npt.NDArray[np.uint64]]
    slow: dict[str, npt.NDArray[np.float64]]
    quality: dict[str, npt.NDArray[np.uint8]]

    def __len__(self) -> int:
        return len(self.time)


@dataclass
class _Stream:
    message: Message
    counter_start: int
    counter_bits: int
    timeout: float
    cycle: float  # in timestamp seconds
    next_counter: int | None = None
    last_payload: int = 0
    last_time: float | None = None
    # (payload, quality, timestamp of the frame or of the one held)
    queue: deque[tuple[int, int, float]] = field(default_factory=deque)
    # after an outage: the drive sample the first frame back belongs to (samples before it
    # that the queue does not cover are LOST for this stream), and the frames since then,
    # which join the queue when that sample is emitted
    resync_index: int | None = None
    rejoin: deque[tuple[int, int, float]] = field(default_factory=deque)
    emitted_payload: int | None = None  # drive group: the payload of the last sample
    timeout_ticks: int = 10  # the timeout in drive samples
    # same-rate and depth: the drive sample completed last when its last frame arrived;
    # drive group: the sample index of its last frame's tick (-1: none yet)
    heard_index: int = -1
    # same-rate: samples emitted LOST since its last frame (delayed frames of those are stale)
    owed: int = 0

    def counter(self, payload: int) -> int:
        return (payload >> self.counter_start) & ((1 << self.counter_bits) - 1)

    def gap(self, counter: int) -> int:
        """Frames missed before this one (0 = in order); < 0 for duplicates/reordered.

        Unambiguous because the timeout is shorter than half the counter's range: a longer
        silence is an outage, after which counting starts afresh."""
        if self.next_counter is None:
            return 0
        modulus = 1 << self.counter_bits
        g = (counter - self.next_counter) % modulus
        return g if g < modulus // 2 else -1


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
        self.streams: dict[str, _Stream] = {}
        self.by_id: dict[int, _Stream] = {}
        drive_cycle = cycle_time_s(db.get_message_by_name(DRIVE_GROUP[0])) or 0.001
        for name in (*DRIVE_GROUP, *SAME_RATE, *SLOW):
            msg = db.get_message_by_name(name)
            start, bits = _counter_layout(msg)
            cycle = cycle_time_s(msg)
            if cycle is None:
                raise ValueError(f"{name}: the DBC gives it no GenMsgCycleTime")
            timeout = stream_timeout(cycle, bits)
            stream = _Stream(
                msg, start, bits, timeout=timeout / time_scale, cycle=cycle / time_scale
            )
            stream.timeout_ticks = round(timeout / drive_cycle)
            self.streams[name] = stream
            self.by_id[msg.frame_id] = stream
        self.dt = cycle_time_s(db.get_message_by_name(DRIVE_GROUP[0])) or 0.001
        self.stats = AssemblerStats(lost_by_message=dict.fromkeys(self.streams, 0))
        self._partial: dict[int, dict[str, int]] = {}
        self._partial_time: dict[int, float] = {}
        self._drive_next: int | None = None
        self._drive_bits = self.streams[DRIVE_GROUP[0]].counter_bits
        # (sample index, time, drive values, first after a restart?) of completed drive
        # samples not yet emitted
        self._ready: deque[tuple[int, float, dict[str, tuple[int, int]], bool]] = deque()
        self._completed = 0  # drive samples completed so far (the next sample's index)
        # Slow frames: (index of the drive sample completed when it arrived, payload).
        # Interpolating over sample indices, not timestamps, keeps the depth on the drive's
        # sample grid however the frames' timestamps jitter (a software host, a busy bus).
        self._depth: deque[tuple[int, int]] = deque()
        self._depth_prev: tuple[int, int] | None = None
        self._now = 0.0
        self._t0: float | None = None
        self._out_time: list[float] = []
        self._out_payload: dict[str, list[int]] = {n: [] for n in (*DRIVE_GROUP, *SAME_RATE)}
        self._out_slow: dict[str, list[float]] = {}
        self._out_quality: dict[str, list[int]] = {n: [] for n in self.streams}
        self._slow_decode = {n: self.streams[n].message for n in SLOW}
        self._slow_cache: dict[int, dict[str, float]] = {}
        # per same-rate stream: (name, stream, its output payloads, its output qualities)
        self._same_out = [
            (n, self.streams[n], self._out_payload[n], self._out_quality[n]) for n in SAME_RATE
        ]
        self._slow_quality = self._out_quality[SLOW[0]]

    # ---- input -------------------------------------------------------------------------
    def push(self, timestamp: float, frame_id: int, data: bytes | bytearray) -> None:
        """Take one received frame and emit the samples it completes."""
        self._push(timestamp, frame_id, data)
        if self._ready:
            self._emit_ready(False)

    def _push(self, timestamp: float, frame_id: int, data: bytes | bytearray) -> None:
        """Take one received frame.

        Samples are emitted as frames arrive (not when ``pop`` is called), so every decision
        that depends on the clock — is a stream silent past its timeout? — is taken at the
        same frame live and offline, whatever the caller's chunking."""
        self.stats.frames += 1
        if self._t0 is None:
            self._t0 = timestamp
        self._now = max(self._now, timestamp)
        stream = self.by_id.get(frame_id)
        if stream is None:
            self.stats.foreign += 1
            return
        if len(data) != stream.message.length:
            self.stats.invalid += 1
            self.stats.invalid_by_reason["wrong_length"] += 1
            return
        payload = int.from_bytes(bytes(data).ljust(8, b"\0"), "little")
        counter = stream.counter(payload)
        name = stream.message.name
        if name in DRIVE_GROUP:
            self._push_drive(stream, name, counter, payload, timestamp)
        else:
            if stream.last_time is not None and (stream.owed or self._lost(stream)):
                # Back after a silence. If the counter simply goes on (and the silence was
                # shorter than the counter's range), the frames were delayed, not lost: keep
                # counting; those of samples that went out without them are stale. Otherwise
                # it is an outage: count afresh, and the samples before this frame stay LOST.
                modulus = 1 << stream.counter_bits
                quiet = timestamp - stream.last_time
                delayed = stream.next_counter == counter and quiet < modulus * stream.cycle
                if not delayed:
                    stream.next_counter = None
                    self._resync(stream)
            elif stream.last_time is None and stream.owed:
                # The first frame of a stream that samples were already emitted without (a
                # sensor node that boots after the drive): it joins at its own tick's sample.
                self._resync(stream)
            gap = stream.gap(counter)
            if gap < 0:
                self.stats.invalid += 1
                self.stats.invalid_by_reason["out_of_order"] += 1
                return
            if gap:
                self.stats.lost += gap
                self.stats.lost_by_message[name] += gap
            stream.heard_index = self._completed - 1
            if stream.owed and name not in SLOW:
                # Delayed: the first ``owed`` ticks since its last frame went out without it
                # (LOST there); this frame is stale if its tick is one of them, else only the
                # ticks after them are missing.
                if gap + 1 <= stream.owed:
                    stream.owed -= gap + 1
                    self.stats.invalid += 1
                    self.stats.invalid_by_reason["stale"] += 1
                    stream.next_counter = (counter + 1) % (1 << stream.counter_bits)
                    stream.last_payload = payload
                    stream.last_time = timestamp
                    return
                gap -= stream.owed
                stream.owed = 0
            elif stream.resync_index == self._completed - 1 and stream.rejoin:
                # Joining after an outage, a second frame before any drive sample came: the
                # earlier ones are older ticks (a burst after the silence); this is the tick's.
                self._drop_stale(stream.rejoin, len(stream.rejoin))
            if name in SLOW:
                self._depth.append((self._completed - 1, payload))
            else:
                queue = stream.queue if stream.resync_index is None else stream.rejoin
                for k in range(gap):  # lost frames, bridged linearly to this one
                    bridged = _interpolate(
                        stream.message, stream.last_payload, payload, (k + 1) / (gap + 1)
                    )
                    queue.append((bridged, FILLED, timestamp - (gap - k) * stream.cycle))
                queue.append((payload, FRESH, timestamp))
            stream.next_counter = (counter + 1) % (1 << stream.counter_bits)
        stream.last_payload = payload
        stream.last_time = timestamp

    def _push_drive(
        self, stream: _Stream, name: str, counter: int, payload: int, timestamp: float
    ) -> None:
        modulus = 1 << self._drive_bits
        if self._drive_next is not None and all(self._lost(self.streams[n]) for n in DRIVE_GROUP):
            # The drive was silent past its timeout. If its counter simply goes on and the
            # silence was shorter than the counter's range, the frames were delayed (a stall
            # of the bus or of this computer): keep counting. Otherwise the counter says
            # nothing about the ticks missed; start counting afresh.
            heard = [t for n in DRIVE_GROUP if (t := self.streams[n].last_time) is not None]
            quiet = timestamp - max(heard) if heard else math.inf
            if not (counter == self._drive_next and quiet < modulus * stream.cycle):
                self._drive_next = None
                self._partial.clear()
                self._partial_time.clear()
                for n in DRIVE_GROUP:  # members not heard since count from here
                    self.streams[n].heard_index = self._completed - 1
        if self._drive_next is not None:
            ahead = (counter - self._drive_next) % modulus
            if ahead >= modulus // 2 or name in self._partial.get(counter, {}):
                self.stats.invalid += 1  # a sample already emitted, or a duplicate
                self.stats.invalid_by_reason["out_of_order"] += 1
                return
        entry = self._partial.setdefault(counter, {})
        self._partial_time.setdefault(counter, timestamp)
        entry[name] = payload
        stream.heard_index = max(stream.heard_index, self._tick_index(counter))
        present = set(entry) | {n for n in DRIVE_GROUP if self._drive_member_lost(n, counter)}
        if present >= set(DRIVE_GROUP):
            self._complete_drive(counter)

    def _resync(self, stream: _Stream) -> None:
        """A same-rate stream back after an outage: its tick's frames follow its drive
        frames, so this first frame belongs to the drive sample completed last before it.
        The frames queued before the outage still belong to the samples they were queued
        for; samples between those and this one are LOST."""
        self._drop_stale(stream.rejoin, len(stream.rejoin))  # a rejoin that never landed
        stream.resync_index = self._completed - 1
        stream.owed = 0

    def _drop_stale(self, queue: deque[tuple[int, int, float]], n: int) -> None:
        for _ in range(min(n, len(queue))):
            queue.popleft()
            self.stats.invalid += 1
            self.stats.invalid_by_reason["stale"] += 1

    def _tick_index(self, counter: int) -> int:
        """The sample index the drive's tick ``counter`` will have."""
        if self._drive_next is None:
            return self._completed
        return self._completed + (counter - self._drive_next) % (1 << self._drive_bits)

    def _drive_member_lost(self, name: str, counter: int) -> bool:
        """A frame of the drive's tick ``counter`` came, and drive message ``name`` has sent
        nothing for more than its timeout in ticks before it."""
        s = self.streams[name]
        return self._tick_index(counter) - s.heard_index > s.timeout_ticks

    def _lost(self, stream: _Stream) -> bool:
        """Silent past its timeout in timestamp seconds (a stream never heard counts from
        the first frame): the sensor-lost status, and the start of an outage."""
        last = stream.last_time if stream.last_time is not None else self._t0
        return last is not None and self._now - last > stream.timeout

    def _silent_ticks(self, stream: _Stream) -> bool:
        """The drive has completed more than the stream's timeout in samples since its last
        frame (or since the start): samples without it are LOST, not waited for."""
        return self._completed - 1 - stream.heard_index > stream.timeout_ticks

    def _complete_drive(self, counter: int) -> None:
        modulus = 1 << self._drive_bits
        restart = self._drive_next is None
        start = counter if self._drive_next is None else self._drive_next
        n = (counter - start) % modulus + 1
        entries = [self._partial.get((start + k) % modulus, {}) for k in range(n)]
        for k in range(n):
            c = (start + k) % modulus
            entry = self._partial.pop(c, {})
            t = self._partial_time.pop(c, None)
            if t is None:  # the whole tick is missing: place it on the grid
                t = self._partial_time.get(counter, self._now) - (n - 1 - k) * self.dt
            values: dict[str, tuple[int, int]] = {}
            for name in DRIVE_GROUP:
                s = self.streams[name]
                if name in entry:
                    values[name] = (entry[name], FRESH)
                    s.next_counter = (c + 1) % modulus
                else:
                    quality = LOST if self._drive_member_lost(name, counter) else FILLED
                    payload = s.emitted_payload
                    if quality == FILLED:
                        self.stats.lost += 1
                        self.stats.lost_by_message[name] += 1
                        # Bridge the lost frame linearly to the stream's next frame (it is
                        # known: this completion is triggered by a later tick), so that a
                        # lost frame does not put a step into the residual filters.
                        later = [j for j in range(k + 1, n) if name in entries[j]]
                        if later and s.emitted_payload is not None:
                            j = later[0]
                            payload = _interpolate(
                                s.message, s.emitted_payload, entries[j][name], 1.0 / (j - k + 1)
                            )
                    values[name] = (payload if payload is not None else s.last_payload, quality)
                s.emitted_payload = values[name][0]
            self._ready.append((self._completed, t, values, restart and k == 0))
            self._completed += 1
        self._drive_next = (counter + 1) % modulus
        # Partial entries behind the new position can never complete.
        for c in [c for c in self._partial if (c - self._drive_next) % modulus >= modulus // 2]:
            self._partial.pop(c, None)
            self._partial_time.pop(c, None)

    # ---- output ------------------------------------------------------------------------
    def _slow_value(self, k: int) -> tuple[int, int, float, int] | None:
        """Bracketing depth payloads and weight at sample k, or None to wait."""
        while self._depth and self._depth[0][0] <= k:
            self._depth_prev = self._depth.popleft()
        # LOST decisions count drive samples (the timeout in ticks), so that they depend on
        # the order of the frames only: the same live and offline, and a stall that delays
        # every node alike loses nothing.
        ticks = self.streams[SLOW[0]].timeout_ticks
        done = self._completed - 1
        if self._depth_prev is None:
            if self._depth:
                return (self._depth[0][1], self._depth[0][1], 0.0, HELD)
            return (0, 0, 0.0, LOST) if done > ticks else None
        k0, p0 = self._depth_prev
        if self._depth:
            k1, p1 = self._depth[0]
            if k1 - k0 > ticks:  # an outage between two frames: held, then LOST
                return (p0, p0, 0.0, LOST if k - k0 > ticks else HELD)
            w = 0.0 if k1 <= k0 else (k - k0) / (k1 - k0)
            return (p0, p1, w, FRESH if k == k0 else HELD)
        if k == k0:
            return (p0, p0, 0.0, FRESH)
        if done - k0 > ticks:  # silent: held, then LOST (its next frame, if any, is late)
            return (p0, p0, 0.0, LOST if k - k0 > ticks else HELD)
        return None

    def _emit_ready(self, flush: bool) -> None:
        while self._ready:
            k, t, values, restart = self._ready[0]
            if restart:
                # The first sample (or the first after a drive outage): same-rate frames
                # queued from earlier ticks have no drive sample; drop them, so that the k-th
                # frame of each stream meets the k-th drive sample from here on.
                for name in SAME_RATE:
                    queue = self.streams[name].queue
                    while queue and queue[0][2] < t - 0.5 * self.dt:
                        queue.popleft()
                        self.stats.invalid += 1
                        self.stats.invalid_by_reason["stale"] += 1
            same: dict[str, tuple[int, int]] = {}
            for name, s, _, _ in self._same_out:
                if s.queue:
                    continue  # frames queued before any outage meet their samples first
                if s.resync_index is not None:
                    # Back after an outage (see _resync). Samples before the one its first
                    # frame back belongs to are LOST. If that sample went out already (LOST:
                    # its frame came after it), the frames of samples gone out are dropped,
                    # so that the stream meets its own ticks.
                    if k < s.resync_index:
                        same[name] = (s.last_payload, LOST)  # still in the outage here
                        continue
                    self._drop_stale(s.rejoin, k - s.resync_index)
                    s.queue, s.rejoin = s.rejoin, s.queue
                    s.resync_index = None
                    if s.queue:
                        continue
                if self._silent_ticks(s):
                    same[name] = (s.last_payload, LOST)
                elif flush:
                    same[name] = (s.last_payload, FILLED)
                    self.stats.late += 1
                else:
                    return  # wait for this stream's frame of the tick
            slow = self._slow_value(k)
            if slow is None:
                if not flush:
                    return
                p = self.streams[SLOW[0]].last_payload
                slow = (p, p, 0.0, HELD)
            self._ready.popleft()
            self._out_time.append(t)
            for name, (payload, quality) in values.items():
                self._out_payload[name].append(payload)
                self._out_quality[name].append(quality)
            for name, s, payloads, qualities in self._same_out:
                if same and name in same:
                    payload, quality = same[name]
                    if quality == LOST and s.resync_index is None:
                        s.owed += 1  # its frame of this tick, if it comes, is stale
                else:
                    payload, quality, _ = s.queue.popleft()
                payloads.append(payload)
                qualities.append(quality)
            p0, p1, w, q = slow
            a_values, b_values = self._slow_decoded(p0), self._slow_decoded(p1)
            for name, a in a_values.items():
                b = b_values[name]
                self._out_slow.setdefault(name, []).append(a + w * (b - a))
            self._slow_quality.append(q)
            self.stats.samples += 1

    def _slow_decoded(self, payload: int) -> dict[str, float]:
        """The depth frame's signals (counter left out), decoded once per payload: the ten
        samples between two depth frames interpolate between the same two."""
        values = self._slow_cache.get(payload)
        if values is None:
            if len(self._slow_cache) >= 8:
                self._slow_cache.clear()
            msg = self._slow_decode[SLOW[0]]
            decoded = decode_numbers(msg, payload.to_bytes(8, "little")[: msg.length])
            values = {k: v for k, v in decoded.items() if not k.endswith("_counter")}
            self._slow_cache[payload] = values
        return values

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

    def lost_streams(self) -> list[str]:
        """Sensor messages silent past their timeout now."""
        return [n for n, s in self.streams.items() if self._lost(s)]


def _interpolate(message: Message, p0: int, p1: int, w: float) -> int:
    """The payload between two frames' payloads at weight w (0: p0, 1: p1), re-encoded by
    cantools (counters interpolated too, which nothing reads from a filled sample)."""
    n = message.length
    a = decode_numbers(message, p0.to_bytes(8, "little")[:n])
    b = decode_numbers(message, p1.to_bytes(8, "little")[:n])
    values = {k: a[k] + w * (b[k] - a[k]) for k in a}
    data = message.encode(values, scaling=True, strict=False)
    return int.from_bytes(bytes(data).ljust(8, b"\0"), "little")
