"""The sample assembler's stream objects: each sensor message's state and its transitions.

A stream counts its frames by their rolling counter (lost frames, duplicates, reordered
frames), knows when it has been silent past its timeout (in timestamp seconds for the
sensor-lost status, in drive samples for the samples it leaves LOST), and decides how it
comes back after a silence: delayed frames keep their count and those of samples gone out
without them are stale; after an outage it joins at its own tick's sample. The drive's three
messages share one counter and complete a sample together (``_DriveTicks``); the same-rate
streams queue their frames for the drive's samples (``_QueuedStream``); the depth brackets
each sample between two of its frames (``_DepthStream``). ``SampleAssembler``
(assembly.py) routes frames to them and emits the samples in order.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from cantools.database.can import Message

from pywinch.diagnosis.decoder import decode_numbers

__all__ = ["FILLED", "FRESH", "HELD", "LOST", "AssemblerStats"]

FRESH, HELD, FILLED, LOST = 0, 1, 2, 3
#: Depth frames whose arrival offsets (from their places by counter) place the next one.
PLACEMENT_FRAMES = 5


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


# A queued frame: (payload, quality, timestamp of the frame or of the one held).
_Queued = tuple[int, int, float]


@dataclass(eq=False)
class _Stream:
    """One sensor message: its rolling counter, its timeouts and its last frame."""

    message: Message
    counter_start: int
    counter_bits: int
    timeout: float  # silence after which it is lost, in timestamp seconds
    cycle: float  # in timestamp seconds
    timeout_ticks: int  # the timeout in drive samples
    stats: AssemblerStats
    next_counter: int | None = None
    last_payload: int = 0
    last_time: float | None = None
    # same-rate and depth: the drive sample completed last when its last frame arrived;
    # drive group: the sample index of its last frame's tick (-1: none yet)
    heard_index: int = -1
    # frames waiting for their samples: the same-rate streams' (the drive's wait in
    # _DriveTicks, the depth's in _DepthStream.frames, so theirs stays empty)
    queue: deque[_Queued] = field(default_factory=deque)

    @property
    def name(self) -> str:
        """The message's name."""
        return self.message.name

    def counter(self, payload: int) -> int:
        """The rolling counter of a frame's payload."""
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

    def silent(self, now: float, t0: float | None) -> bool:
        """Silent past its timeout in timestamp seconds (a stream never heard counts from
        the first frame ``t0``): the sensor-lost status, and the start of an outage."""
        last = self.last_time if self.last_time is not None else t0
        return last is not None and now - last > self.timeout

    def silent_ticks(self, completed: int) -> bool:
        """The drive has completed more than the timeout in samples since its last frame
        (or since the start): samples without it are LOST, not waited for."""
        return completed - 1 - self.heard_index > self.timeout_ticks

    def delayed(self, counter: int, quiet: float) -> bool:
        """Back after ``quiet`` seconds with the counter simply going on: if the silence was
        shorter than the counter's range, the frames were delayed, not lost."""
        return counter == self.next_counter and quiet < (1 << self.counter_bits) * self.cycle

    def heard(self, counter: int, payload: int, timestamp: float) -> None:
        """A frame taken: the counter expected next, the last payload and time."""
        self.next_counter = (counter + 1) % (1 << self.counter_bits)
        self.last_payload = payload
        self.last_time = timestamp

    def count_lost(self, frames: int) -> None:
        """Frames missing according to the counter."""
        self.stats.lost += frames
        self.stats.lost_by_message[self.message.name] += frames

    def invalid(self, reason: str, frames: int = 1) -> None:
        """Frames dropped (``reason``: a key of ``AssemblerStats.invalid_by_reason``)."""
        self.stats.invalid += frames
        self.stats.invalid_by_reason[reason] += frames


@dataclass(eq=False)
class _QueuedStream(_Stream):
    """A same-rate stream (drum encoder, bearing probes): its frames queued, in order, for
    the drive's samples; the counter tells lost frames (bridged, FILLED)."""

    # after an outage: the drive sample the first frame back belongs to (samples before it
    # that the queue does not cover are LOST for this stream), and the frames since then,
    # which join the queue when that sample is emitted
    resync_index: int | None = None
    rejoin: deque[_Queued] = field(default_factory=deque)
    # samples emitted LOST since its last frame (delayed frames of those are stale)
    owed: int = 0

    def arrive(
        self, counter: int, payload: int, timestamp: float, completed: int, now: float,
        t0: float | None,
    ) -> None:  # fmt: skip
        """A frame of this stream (``completed``: the drive samples completed so far;
        ``now``, ``t0``: the clock and the first frame's time, as for ``silent``)."""
        if self.last_time is not None and (self.owed or self.silent(now, t0)):
            # Back after a silence. If the counter simply goes on, the frames were delayed:
            # keep counting; those of samples that went out without them are stale.
            # Otherwise it is an outage: count afresh, the samples before this frame LOST.
            if not self.delayed(counter, timestamp - self.last_time):
                self.next_counter = None
                self.resync(completed)
        elif self.last_time is None and self.owed:
            # The first frame of a stream that samples were already emitted without (a
            # sensor node that boots after the drive): it joins at its own tick's sample.
            self.resync(completed)
        gap = self.gap(counter)
        if gap < 0:
            self.invalid("out_of_order")
            return
        if gap:
            self.count_lost(gap)
        self.heard_index = completed - 1
        if self.owed:
            # Delayed: the first ``owed`` ticks since its last frame went out without it
            # (LOST there); this frame is stale if its tick is one of them, else only the
            # ticks after them are missing.
            if gap + 1 <= self.owed:
                self.owed -= gap + 1
                self.invalid("stale")
                self.heard(counter, payload, timestamp)
                return
            gap -= self.owed
            self.owed = 0
        elif self.resync_index == completed - 1 and self.rejoin:
            # Joining after an outage, a second frame before any drive sample came: the
            # earlier ones are older ticks (a burst after the silence); this is the tick's.
            self.drop_stale(self.rejoin, len(self.rejoin))
        queue = self.queue if self.resync_index is None else self.rejoin
        for k in range(gap):  # lost frames, bridged linearly to this one
            bridged = _interpolate(self.message, self.last_payload, payload, (k + 1) / (gap + 1))
            queue.append((bridged, FILLED, timestamp - (gap - k) * self.cycle))
        queue.append((payload, FRESH, timestamp))
        self.heard(counter, payload, timestamp)

    def resync(self, completed: int) -> None:
        """Back after an outage: its tick's frames follow its drive frames, so this first
        frame belongs to the drive sample completed last before it. The frames queued
        before the outage still belong to the samples they were queued for; samples between
        those and this one are LOST."""
        self.drop_stale(self.rejoin, len(self.rejoin))  # a rejoin that never landed
        self.resync_index = completed - 1
        self.owed = 0

    def drop_stale(self, queue: deque[_Queued], n: int) -> None:
        """Drop the first ``n`` frames of ``queue``: their samples are gone."""
        for _ in range(min(n, len(queue))):
            queue.popleft()
            self.invalid("stale")

    def drop_before(self, t: float) -> None:
        """The first sample after a restart of the drive's samples, at ``t``: frames queued
        from earlier ticks have no sample to meet."""
        while self.queue and self.queue[0][2] < t:
            self.queue.popleft()
            self.invalid("stale")

    def unqueued(self, k: int, completed: int, flush: bool) -> tuple[int, int] | None:
        """Drive sample ``k`` has no frame of this stream queued: (payload, quality) to
        emit instead, ``None`` to wait for its frame, or the queue head's own values when
        a rejoin after an outage lands here (emitted from the queue)."""
        if self.resync_index is not None:
            # Back after an outage (see resync). Samples before the one its first frame
            # back belongs to are LOST. If that sample went out already (LOST: its frame
            # came after it), the frames of samples gone out are dropped, so that the
            # stream meets its own ticks.
            if k < self.resync_index:
                return (self.last_payload, LOST)  # still in the outage here
            self.drop_stale(self.rejoin, k - self.resync_index)
            self.queue, self.rejoin = self.rejoin, self.queue
            self.resync_index = None
            if self.queue:
                head = self.queue[0]  # emitted from the queue
                return (head[0], head[1])
        if self.silent_ticks(completed):
            return (self.last_payload, LOST)
        if flush:
            self.stats.late += 1
            return (self.last_payload, FILLED)
        return None  # wait for this stream's frame of the tick

    def missed(self) -> None:
        """A sample went out LOST for this stream with no frame queued: a delayed frame of
        its tick, if it comes, is stale (not while an outage's rejoin is pending)."""
        if self.resync_index is None:
            self.owed += 1


@dataclass(eq=False)
class _DepthStream(_Stream):
    """The slow depth stream: each sample is interpolated between the frames around it, so
    a sample waits for the next frame; its frames are placed on the drive's sample grid."""

    # (the drive sample it belongs to, payload)
    frames: deque[tuple[int, int]] = field(default_factory=deque)
    prev: tuple[int, int] | None = None
    origin: int = 0  # the first drive sample of the segment (never heard before it)
    ticks_per_frame: float = 10.0  # drive samples per depth cycle
    # Placement by counter: the sample of the frame the count started from, the frames
    # counted since, and the latest arrivals' offsets from the places the count gives.
    anchor: int | None = None
    counted: int = 0
    offsets: deque[int] = field(default_factory=lambda: deque(maxlen=PLACEMENT_FRAMES))
    _decoded: dict[int, dict[str, float]] = field(default_factory=dict)

    def arrive(
        self, counter: int, payload: int, timestamp: float, completed: int, now: float,
        t0: float | None,
    ) -> None:  # fmt: skip
        """A depth frame (arguments as ``_QueuedStream.arrive``)."""
        back = self.last_time is not None and self.silent(now, t0)
        if back and not self.delayed(counter, timestamp - (self.last_time or 0.0)):
            self.next_counter = None  # back after an outage: count afresh
        afresh = self.next_counter is None
        gap = self.gap(counter)
        if gap < 0:
            self.invalid("out_of_order")
            return
        if gap:
            self.count_lost(gap)
        self.heard_index = completed - 1
        # Interpolating over sample indices, not timestamps, keeps the depth on the drive's
        # sample grid however the frames' timestamps jitter (a software host, a busy bus).
        self.frames.append((self.place(completed - 1, gap, afresh), payload))
        self.heard(counter, payload, timestamp)

    def place(self, arrived: int, gap: int, afresh: bool) -> int:
        """The drive sample a frame belongs to, by its counter: the place ``ticks_per_frame``
        samples per count after the frame the count started from, moved by the median
        offset of the latest arrivals (``arrived``: the drive sample completed last when
        it came) from their counted places.

        By arrival alone, a depth frame moved by a few places among the drive's frames (a
        reordering bus or log) lands a tick early or late, and the second derivative of the
        depth (r33) sees a step; the median of the last ``PLACEMENT_FRAMES`` offsets
        ignores such a frame yet follows a real drift of the depth node's clock against the
        drive's within a few frames. Counting starts afresh with the stream's."""
        if afresh or self.anchor is None:
            self.anchor, self.counted = arrived, 0
            self.offsets.clear()
        else:
            self.counted += gap + 1
        counted = self.anchor + round(self.counted * self.ticks_per_frame)
        self.offsets.append(arrived - counted)
        return counted + sorted(self.offsets)[len(self.offsets) // 2]

    def value_at(self, k: int, completed: int) -> tuple[int, int, float, int] | None:
        """Bracketing payloads, weight and quality at drive sample k, or None to wait."""
        while self.frames and self.frames[0][0] <= k:
            self.prev = self.frames.popleft()
        # LOST decisions count drive samples (the timeout in ticks), so that they depend on
        # the order of the frames only: the same live and offline, and a stall that delays
        # every node alike loses nothing.
        ticks = self.timeout_ticks
        done = completed - 1
        if self.prev is None:
            if self.frames:
                return (self.frames[0][1], self.frames[0][1], 0.0, HELD)
            return (0, 0, 0.0, LOST) if done - self.origin > ticks else None
        k0, p0 = self.prev
        if self.frames:
            k1, p1 = self.frames[0]
            if k1 - k0 > ticks:  # an outage between two frames: held, then LOST
                return (p0, p0, 0.0, LOST if k - k0 > ticks else HELD)
            w = 0.0 if k1 <= k0 else (k - k0) / (k1 - k0)
            return (p0, p1, w, FRESH if k == k0 else HELD)
        if k == k0:
            return (p0, p0, 0.0, FRESH)
        if done - k0 > ticks:  # silent: held, then LOST (its next frame, if any, is late)
            return (p0, p0, 0.0, LOST if k - k0 > ticks else HELD)
        return None

    def decoded(self, payload: int) -> dict[str, float]:
        """A frame's signals (counter left out), decoded once per payload: the ten samples
        between two depth frames interpolate between the same two."""
        values = self._decoded.get(payload)
        if values is None:
            if len(self._decoded) >= 8:
                self._decoded.clear()
            msg = self.message
            decoded = decode_numbers(msg, payload.to_bytes(8, "little")[: msg.length])
            values = {k: v for k, v in decoded.items() if not k.endswith("_counter")}
            self._decoded[payload] = values
        return values


@dataclass(eq=False)
class _DriveMember(_Stream):
    """One of the drive's three messages (their frames tick together, ``_DriveTicks``)."""

    emitted_payload: int | None = None  # the payload of the last sample

    def lost_at(self, tick_index: int) -> bool:
        """Nothing sent for more than its timeout in ticks before drive sample
        ``tick_index``: LOST there, not waited for."""
        return tick_index - self.heard_index > self.timeout_ticks


# A completed drive sample: (sample index, time, drive values (payload, quality) by
# message, first after a restart of the drive's samples?)
_Ready = tuple[int, float, dict[str, tuple[int, int]], bool]


class _DriveTicks:
    """The drive's three messages with their one shared rolling counter: a tick is
    complete when every member has sent its frame of it or is LOST; the counter tells
    whole ticks missing, duplicates and frames of ticks already emitted."""

    def __init__(self, members: list[_DriveMember], dt: float) -> None:
        self.members = members
        self.dt = dt
        self.bits = members[0].counter_bits
        self.next: int | None = None  # counter of the next tick to complete
        self.partial: dict[int, dict[str, int]] = {}  # counter -> payloads by member
        self.partial_time: dict[int, float] = {}

    def tick_index(self, counter: int, completed: int) -> int:
        """The sample index the tick ``counter`` will have."""
        if self.next is None:
            return completed
        return completed + (counter - self.next) % (1 << self.bits)

    def member_lost(self, member: _DriveMember, counter: int, completed: int) -> bool:
        """A frame of tick ``counter`` came, and ``member`` has sent nothing for more than
        its timeout in ticks before it."""
        return member.lost_at(self.tick_index(counter, completed))

    def arrive(
        self, member: _DriveMember, counter: int, payload: int, timestamp: float, completed: int,
        now: float, t0: float | None,
    ) -> bool:  # fmt: skip
        """A frame of ``member`` (other arguments as ``_QueuedStream.arrive``); True when it
        completes the tick ``counter`` (then call ``complete``)."""
        modulus = 1 << self.bits
        if self.next is not None and all(m.silent(now, t0) for m in self.members):
            # The drive was silent past its timeout. If its counter simply goes on and the
            # silence was shorter than the counter's range, the frames were delayed (a stall
            # of the bus or of this computer): keep counting. Otherwise the counter says
            # nothing about the ticks missed; start counting afresh.
            heard = [t for m in self.members if (t := m.last_time) is not None]
            quiet = timestamp - max(heard) if heard else math.inf
            if not (counter == self.next and quiet < modulus * member.cycle):
                self.restart(completed)
        if self.next is not None:
            ahead = (counter - self.next) % modulus
            if ahead >= modulus // 2:
                # A tick already emitted: a duplicate or reordered frame, or the frame of a
                # member that was LOST there (the tick completed without it). Either way the
                # member is alive at that tick: its next tick waits for it again, so that a
                # member back from an outage rejoins instead of trailing its ticks for good.
                back = (self.next - counter) % modulus
                member.heard_index = max(member.heard_index, completed - back)
                member.invalid("out_of_order")
                return False
            if member.name in self.partial.get(counter, {}):
                member.invalid("out_of_order")  # a duplicate
                return False
        entry = self.partial.setdefault(counter, {})
        self.partial_time.setdefault(counter, timestamp)
        entry[member.name] = payload
        member.heard_index = max(member.heard_index, self.tick_index(counter, completed))
        return all(m.name in entry or self.member_lost(m, counter, completed) for m in self.members)

    def restart(self, completed: int) -> None:
        """Count afresh from the next frame (after an outage, or a counter jump that the
        time does not explain): the ticks missed are not placed on the grid."""
        self.next = None
        self.partial.clear()
        self.partial_time.clear()
        for m in self.members:  # members not heard since count from here
            m.heard_index = completed - 1

    def complete(self, counter: int, completed: int, now: float, ready: deque[_Ready]) -> int:
        """Tick ``counter`` and every tick before it not yet emitted go to ``ready`` (ticks
        missing altogether are placed on the grid); returns the samples completed now."""
        modulus = 1 << self.bits
        restart = self.next is None
        start = counter if self.next is None else self.next
        n = (counter - start) % modulus + 1
        entries = [self.partial.get((start + k) % modulus, {}) for k in range(n)]
        for k in range(n):
            c = (start + k) % modulus
            entry = self.partial.pop(c, {})
            t = self.partial_time.pop(c, None)
            if t is None:  # the whole tick is missing: place it on the grid
                t = self.partial_time.get(counter, now) - (n - 1 - k) * self.dt
            values: dict[str, tuple[int, int]] = {}
            for m in self.members:
                name = m.name
                if name in entry:
                    values[name] = (entry[name], FRESH)
                    m.next_counter = (c + 1) % modulus
                else:
                    quality = LOST if self.member_lost(m, counter, completed) else FILLED
                    payload = m.emitted_payload
                    if quality == FILLED:
                        m.count_lost(1)
                        # Bridge the lost frame linearly to the member's next frame (it is
                        # known: this completion is triggered by a later tick), so that a
                        # lost frame does not put a step into the residual filters.
                        later = [j for j in range(k + 1, n) if name in entries[j]]
                        if later and m.emitted_payload is not None:
                            j = later[0]
                            payload = _interpolate(
                                m.message, m.emitted_payload, entries[j][name], 1.0 / (j - k + 1)
                            )
                    values[name] = (payload if payload is not None else m.last_payload, quality)
                m.emitted_payload = values[name][0]
            ready.append((completed, t, values, restart and k == 0))
            completed += 1
        self.next = (counter + 1) % modulus
        # Partial entries behind the new position can never complete.
        for c in [c for c in self.partial if (c - self.next) % modulus >= modulus // 2]:
            self.partial.pop(c, None)
            self.partial_time.pop(c, None)
        return completed


def _interpolate(message: Message, p0: int, p1: int, w: float) -> int:
    """The payload between two frames' payloads at weight w (0: p0, 1: p1), re-encoded by
    cantools (counters interpolated too, which nothing reads from a filled sample)."""
    n = message.length
    a = decode_numbers(message, p0.to_bytes(8, "little")[:n])
    b = decode_numbers(message, p1.to_bytes(8, "little")[:n])
    values = {k: a[k] + w * (b[k] - a[k]) for k in a}
    data = message.encode(values, scaling=True, strict=False)
    return int.from_bytes(bytes(data).ljust(8, b"\0"), "little")
