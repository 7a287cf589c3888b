"""Stream integrity: the stage between the received frames and the sample assembly.

Every frame passes here first, live and offline alike, and its verdict depends only on the
frames before it (and, for a suspicious timestamp, on the one frame after it), so the live
service and a replay of its log decide the same. The stage finds the discontinuities that
the assembler's rolling-counter bookkeeping alone would mistake for data:

- **bad timestamps**: a non-finite timestamp is dropped. A frame more than ``JUMP`` ahead of
  the clock or more than ``BACK`` behind it is held until the next frame: if that one
  confirms the new time (it is near it), the time really jumped (a stall, a clock step, a
  second log joined on); if not, the held frame's timestamp was corrupt and it is dropped
  (``bad_timestamp``). So one corrupt timestamp (+1 s, 10⁹ s, backwards) never moves the
  clock that the sensor timeouts run on.
- **duplicates and replays**: a sensor frame out of its counter's order (or back in time)
  whose exact payload (counter included) was taken from its stream in the last ``HISTORY``
  frames is a copy (a repeated block of log lines, a burst replayed alongside the live
  stream) and is dropped. A frame in order is never a copy: payloads recur by themselves
  (the bearings' 4-bit counters and quantised values, a winch at standstill).
- **counter jumps**: a stream whose counter jumps further ahead than the time since its last
  frame explains restarts its counting (``counter_jump``): the assembler treats it as back
  after an outage and aligns it to its own tick, instead of bridging tens of frames that
  were never sent and shifting it against the other streams for good.
- **the whole bus silent** for more than ``BUS_GAP`` whose frames do not simply go on (a
  counter that continues means the frames were delayed, a stall: nothing is lost), and
  **time going backwards** for good (two logs joined with ``cat``, a restarted recorder):
  a segment boundary (``bus_gap``, ``log_segment``). The assembler then starts counting
  afresh, the samples of the gap do not exist (they are never fed to a filter), and every
  residual's filters and CUSUM restart with their warm-up.

The verdicts come out as ``Admitted`` frames with an action for the assembler, and every
condition as an ``IntegrityEvent`` (the timeline, JSON, and ``GW_Status.gw_state`` =
degraded while the diagnosis recovers from it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cantools.database.can import Database

from pywinch.contract import IntegCondition as Kind
from pywinch.dbc import cycle_time_s
from pywinch.diagnosis.assembly import _counter_layout, stream_timeout

__all__ = [
    "BACK",
    "BUS_GAP",
    "HISTORY",
    "JUMP",
    "Admitted",
    "IntegrityEvent",
    "IntegrityStats",
    "StreamIntegrity",
]

#: A frame this far ahead of the clock [s of timestamps] is held until the next confirms it.
JUMP = 0.1
#: A frame this far behind the clock is held too (frames of one bus may jitter by less).
BACK = 0.005
#: Every sensor stream (or the drive) silent this long [s], counters not going on: a
#: segment boundary (one drive tick lost is bridged; two or more leave the filters a step).
BUS_GAP = 0.0025
#: Frames a counter may run ahead of the time since the stream's last frame (jitter of
#: the timestamps, a frame reordered with its neighbour) before it counts as a jump.
JITTER = 2.0
#: A stall (counters going on) longer than this [s] is reported as a ``time_jump``.
STALL = 0.25
#: Copies after this long [s] without one are reported as a new ``duplicates`` event.
COPIES_QUIET = 1.0
#: Copies in a row, each following the one before, that are a counter jump after all.
RUN = 3
#: Frames per stream whose payloads are remembered to tell copies (2 s of a 1 ms stream).
HISTORY = 2048

# Actions for the assembler, before it takes the frame.
PASS, SEGMENT, RESTART = 0, 1, 2


@dataclass(frozen=True)
class IntegrityEvent:
    """A discontinuity of the frames: when, what, which streams, and in words."""

    time: float
    kind: str  # bus_gap, tick_gap, log_segment, time_jump, bad_timestamp, duplicates, counter_jump
    streams: tuple[str, ...] = ()
    detail: str = ""


#: The kinds of event, for the counts and the timeline (the DBC's GW_Integrity.integ_condition
#: labels, so that the bus reports them by the same names).
KINDS = (
    Kind.bus_gap.name,
    Kind.tick_gap.name,
    Kind.log_segment.name,
    Kind.time_jump.name,
    Kind.bad_timestamp.name,
    Kind.duplicates.name,
    Kind.counter_jump.name,
)


@dataclass
class IntegrityStats:
    """What the integrity stage found, counted by kind (frames dropped: its own count)."""

    events: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    dropped: int = 0  # frames never handed to the assembler (bad time, copies)
    copies: int = 0  # of them copies (duplicated or replayed frames)
    segments: int = 1  # the log's / the bus's continuous segments so far
    samples_lost: int = 0  # drive ticks that fell into bus and tick gaps (never assembled)


# A frame handed on: (timestamp, identifier, data, action for the assembler)
Admitted = tuple[float, int, bytes, int]


@dataclass(eq=False)
class _Track:
    """One sensor stream as the integrity stage follows it."""

    name: str
    counter_start: int
    counter_mask: int
    modulus: int
    cycle: float  # timestamp seconds
    timeout: float  # silence after which its counting starts afresh anyway
    next: int | None = None
    last_time: float = -math.inf
    # the drive's members: subtracted from the counter after a jump of this member alone,
    # so that it goes on counting with its siblings' ticks (0: none)
    offset: int = 0
    # a run of frames told copies in a row, each the one after the one before: the stream's
    # next counter when it began (a frame taken in order ends it), its length, its next
    run_from: int | None = None
    run_len: int = 0
    run_next: int = 0
    recent: dict[int, int] = field(default_factory=dict)  # payload -> copies in history
    order: list[int] = field(default_factory=list)  # history ring
    head: int = 0

    def remember(self, payload: int) -> None:
        """A frame taken: its payload joins the history (the oldest leaves it)."""
        recent = self.recent
        recent[payload] = recent.get(payload, 0) + 1
        if len(self.order) < HISTORY:
            self.order.append(payload)
            return
        old = self.order[self.head]
        self.order[self.head] = payload
        self.head = (self.head + 1) % HISTORY
        left = recent[old] - 1
        if left:
            recent[old] = left
        else:
            del recent[old]

    def forget_counting(self, keep_offset: bool = False) -> None:
        """A segment boundary: the counter is followed afresh, copies told afresh (and the
        realignment forgotten, unless the counters only jumped: a restart resets them all)."""
        if not keep_offset:
            self.offset = 0
        self.next = None
        self.run_from = None
        self.last_time = -math.inf
        self.recent.clear()
        self.order.clear()
        self.head = 0


class StreamIntegrity:
    """Frames in (``push``), the frames to assemble with their actions out."""

    def __init__(
        self,
        db: Database,
        time_scale: float = 1.0,
        streams: tuple[str, ...] = (),
        clock: tuple[str, ...] = (),
    ) -> None:
        """``streams``: the sensor messages (each with a ``*_counter`` signal and a cycle
        time); ``clock``: those of them whose ticks are the samples (the drive's);
        ``time_scale`` as for the assembler (the cycles stretch by its inverse)."""
        self.tracks: dict[int, _Track] = {}
        for name in streams:
            msg = db.get_message_by_name(name)
            start, bits = _counter_layout(msg)
            cycle = cycle_time_s(msg) or 0.001
            self.tracks[msg.frame_id] = _Track(
                name,
                start,
                ((1 << bits) - 1) << start,
                1 << bits,
                cycle / time_scale,
                stream_timeout(cycle, bits) / time_scale,
            )
        self.gap = BUS_GAP / time_scale
        self.stall = STALL / time_scale
        # the drive's messages: their ticks are the samples (``clock``: its frames)
        self.clock_ids = frozenset(i for i, tr in self.tracks.items() if tr.name in clock)
        # the drive's tick on the timestamps' clock (the samples lost in a gap)
        self.tick = min((self.tracks[i].cycle for i in self.clock_ids), default=0.001 / time_scale)
        self.last_clock = -math.inf
        self.clock: float | None = None  # the latest timestamp taken
        self.last_sensor: float | None = None  # the latest sensor frame taken
        self.pending: tuple[float, int, bytes] | None = None
        # a drive frame whose counter jumped, the first of its tick: held until the next
        # drive frame tells whether the whole drive jumped or this member alone
        self.held: tuple[float, int, bytes] | None = None
        self.events: list[IntegrityEvent] = []
        self.stats = IntegrityStats()
        self._dup_last: float | None = None  # clock at the last copy dropped

    # ---- input ---------------------------------------------------------------------------
    def push(self, t: float, frame_id: int, data: bytes) -> list[Admitted]:
        """One received frame; the frames to hand to the assembler now (none, it, or a held
        one before it) with their actions."""
        track = self.tracks.get(frame_id)
        last = self.last_sensor
        if track is not None and self.pending is None and self.held is None and last is not None:
            # The common case, decided first: a sensor frame in its counter's order, with
            # the bus going on (no gap, no jump): taken as it is.
            payload = int.from_bytes(data, "little")
            counter = (payload & track.counter_mask) >> track.counter_start
            if (
                counter == track.next
                and not track.offset
                and last - BACK <= t <= last + self.gap
                and t >= track.last_time - BACK
                and t >= self.clock - BACK  # type: ignore[operator]  # set with last
            ):
                if t > last:
                    self.last_sensor = t
                    if self.clock is None or t > self.clock:
                        self.clock = t
                if frame_id in self.clock_ids and t > self.last_clock:
                    self.last_clock = t
                track.next = (counter + 1) % track.modulus
                track.last_time = t
                track.remember(payload)
                return [(t, frame_id, data, PASS)]
        out: list[Admitted] = []
        if self.held is not None:
            out += self._decide_held(track, frame_id, data, t)
        if not math.isfinite(t):
            self._drop_time(self.clock if self.clock is not None else 0.0, "not finite")
            return out
        clock = self.clock
        if self.pending is not None:
            pt, pid, pdata = self.pending
            self.pending = None
            assert clock is not None
            back = pt < clock - BACK
            confirmed = t >= pt - BACK and (not back or t < clock - BACK)
            if confirmed:
                out += self._take(pt, pid, pdata, backwards=back)
                clock = self.clock
            else:
                self._drop_time(clock, f"{pt - clock:+.6g} s off the clock")
        track = self.tracks.get(frame_id)
        if clock is not None and (t > clock + JUMP or t < clock - BACK):
            if track is None:
                t = clock  # a passive frame: taken at the clock's time
            elif t < clock - BACK and self._copy(track, frame_id, data):
                return out  # a copy with its old timestamp (a repeated block of lines)
            else:
                self.pending = (t, frame_id, data)
                return out
        out += self._take(t, frame_id, data, backwards=False)
        return out

    def flush(self) -> list[Admitted]:
        """The end of a log: a frame still held for its timestamp cannot be confirmed; it is
        dropped. A drive frame held for its siblings' word is taken as the whole drive's
        jump. Returns the frames to assemble still."""
        out = self._decide_held(None, -1, b"", math.nan) if self.held is not None else []
        if self.pending is not None:
            pt = self.pending[0]
            self.pending = None
            self._drop_time(self.clock if self.clock is not None else pt, "unconfirmed at the end")
        return out

    # ---- decisions -----------------------------------------------------------------------
    def _decide_held(
        self, track: _Track | None, frame_id: int, data: bytes, t: float
    ) -> list[Admitted]:
        """The held drive frame, decided by the frame after it: a sibling in its order says
        the held member jumped alone; anything else, that the whole drive did."""
        assert self.held is not None
        ht, hid, hdata = self.held
        self.held = None
        alone = False
        if track is not None and frame_id in self.clock_ids and frame_id != hid:
            payload = int.from_bytes(data, "little")
            counter = self._counter(track, payload)
            alone = math.isfinite(t) and counter == track.next
        return self._take(ht, hid, hdata, backwards=False, alone=alone)

    @staticmethod
    def _counter(track: _Track, payload: int) -> int:
        counter = (payload & track.counter_mask) >> track.counter_start
        return (counter - track.offset) % track.modulus if track.offset else counter

    def _alone(self, track: _Track, expected: int) -> bool | None:
        """Did this drive member's counter jump alone? True if a sibling already sent its
        frame of this tick (``expected``) in order, None if none has yet (undecided)."""
        siblings = [s for i, s in self.tracks.items() if i in self.clock_ids and s is not track]
        if any(s.next == (expected + 1) % s.modulus for s in siblings):
            return True
        return None if any(s.next == expected for s in siblings) else False

    def _take(
        self, t: float, frame_id: int, data: bytes, backwards: bool, alone: bool | None = None
    ) -> list[Admitted]:
        track = self.tracks.get(frame_id)
        if track is None:
            self.clock = t if self.clock is None or backwards else max(self.clock, t)
            return [(t, frame_id, data, PASS)]
        payload = int.from_bytes(data, "little")  # at most 8 bytes (else: wrong length)
        counter = self._counter(track, payload)
        if track.offset and not track.counter_mask >> (8 * len(data)):
            # realigned: the assembler sees the counter of its siblings' ticks
            payload = (payload & ~track.counter_mask) | (counter << track.counter_start)
            data = payload.to_bytes(len(data), "little")
        action = PASS
        run = track.run_from is not None and track.run_from == track.next
        if alone is not None:
            pass  # a drive frame held for its siblings' word: told no copy already
        elif run and counter == track.run_next and track.run_len + 1 >= RUN:
            # Frames told copies, each following the one before while the stream's own
            # frame never came: not copies but the stream going on after a counter jump (a
            # winch at rest repeats its payloads). The jump is handled as such below.
            track.run_from = None
        elif (
            not backwards
            and payload in track.recent
            and self._copy(track, frame_id, data, payload, counter, t)
        ):
            if run and counter == track.run_next:
                track.run_len += 1
            else:
                track.run_from, track.run_len = track.next, 1
            track.run_next = (counter + 1) % track.modulus
            return []  # a copy (before it can look like a gap or a jump)
        if backwards:
            self._segment(t, Kind.log_segment.name, f"time back by {(self.clock or t) - t:.6g} s")
            action = SEGMENT
        elif self.last_sensor is not None and t - self.last_sensor > self.gap:
            quiet = t - self.last_sensor
            if counter == track.next:  # delayed, not lost: the samples go on
                if quiet > self.stall:
                    self._event(t, Kind.time_jump.name, (), f"+{quiet:.6g} s, counters going on")
            else:
                self._segment(t, Kind.bus_gap.name, f"every node silent {quiet:.6g} s")
                self._lost_ticks(quiet)
                action = SEGMENT
        elif frame_id in self.clock_ids and track.next is not None and counter != track.next:
            # The drive's ticks are the samples: a hole in them (silent, or a counter jump
            # the time does not explain) is a hole in the sample grid for every residual.
            quiet = t - self.last_clock
            ahead = (counter - track.next) % track.modulus
            own = (t - track.last_time) / track.cycle  # its own silence, in frames
            if quiet > self.gap:
                self._segment(
                    t, Kind.tick_gap.name, f"the drive (the sample clock) silent {quiet:.6g} s"
                )
                self._lost_ticks(quiet)
                action = SEGMENT
            elif ahead < track.modulus // 2 and ahead > own + JITTER:
                if track.counter_mask >> (8 * len(data)):
                    alone = False  # too short to hold its counter: no member to realign
                # The counter jumped. The drive's three messages are one sample: if this
                # member jumped alone (its siblings go on), it is realigned to their ticks
                # (its counter shifted back by the jump); either way the tick is a hole in
                # the sample grid (its samples never exist, every residual restarts).
                expected = (track.next + max(0, round(own) - 1)) % track.modulus
                if alone is None:
                    alone = self._alone(track, expected)
                if alone is None:
                    self.held = (t, frame_id, data)  # the first of its tick: ask the next
                    return []
                jump = (counter - expected) % track.modulus
                if alone:
                    detail = f"{track.name} counter +{jump} alone: realigned to its siblings"
                else:
                    detail = f"the drive (the sample clock) counter +{ahead}"
                self._segment(t, Kind.tick_gap.name, detail, keep_offsets=True)
                self.stats.samples_lost += 1 if alone else ahead  # the hole in the grid
                action = SEGMENT
                if alone:
                    track.offset = (track.offset + jump) % track.modulus
                    counter = expected
                    payload = (payload & ~track.counter_mask) | (counter << track.counter_start)
                    data = payload.to_bytes(len(data), "little")
        if action == PASS and track.next is not None and t - track.last_time <= track.timeout:
            ahead = (counter - track.next) % track.modulus
            if 0 < ahead < track.modulus // 2:
                explained = (t - track.last_time) / track.cycle + JITTER
                if ahead > explained:
                    self._event(t, Kind.counter_jump.name, (track.name,), f"+{ahead} frames")
                    action = RESTART
            elif ahead and t - track.last_time >= 0.5 * track.cycle:
                # "behind" but a cycle after its predecessor, and no copy: not an old frame
                # come late but the count jumped into the other half of a short counter
                # (Bearing1's 4-bit counter +57 = 7 behind): the stream restarts, else its
                # frames are dropped as copies and it rejoins misaligned (a false r20)
                back = track.modulus - ahead
                self._event(t, Kind.counter_jump.name, (track.name,), f"-{back} frames")
                action = RESTART
            elif ahead:  # behind: reordered or a copy of a frame not remembered
                self.clock = max(self.clock or t, t)
                return [(t, frame_id, data, PASS)]  # the assembler drops it, counted
        self.clock = t if self.clock is None or backwards else max(self.clock, t)
        self.last_sensor = t if self.last_sensor is None or backwards else max(self.last_sensor, t)
        if frame_id in self.clock_ids:
            self.last_clock = t if action == SEGMENT else max(self.last_clock, t)
        track.next = (counter + 1) % track.modulus
        track.last_time = t
        track.remember(payload)
        return [(t, frame_id, data, action)]

    def _copy(
        self, track: _Track, frame_id: int, data: bytes, payload: int | None = None,
        counter: int | None = None, t: float | None = None,
    ) -> bool:  # fmt: skip
        """A copy of a frame taken before (dropped and counted)."""
        if payload is None:
            payload = int.from_bytes(data, "little")
        if payload not in track.recent:
            return False
        if counter is not None and t is not None:
            if track.next is None or counter == track.next:
                # In order: the stream going on. Its payloads recur by themselves (a short
                # counter and quantised values, a winch at standstill), so only a frame out
                # of its counter's order, or back in time, can be told a copy.
                return False
            ahead = (counter - track.next) % track.modulus
            if ahead < track.modulus // 2 and ahead <= (t - track.last_time) / track.cycle:
                return False  # frames lost, the time says so: the stream going on
        self.stats.dropped += 1
        self.stats.copies += 1
        now = self.clock if self.clock is not None else 0.0
        if self._dup_last is None or now - self._dup_last > COPIES_QUIET:
            self._event(now, Kind.duplicates.name, (track.name,), "copies of frames already taken")
        self._dup_last = now
        return True

    def _segment(self, t: float, kind: str, detail: str, keep_offsets: bool = False) -> None:
        self._event(t, kind, (), detail)
        self.stats.segments += 1
        for track in self.tracks.values():
            track.forget_counting(keep_offsets)
        self.clock = t
        self.last_sensor = None

    def _lost_ticks(self, quiet: float) -> None:
        """The drive ticks a silence of ``quiet`` seconds between two frames left out."""
        self.stats.samples_lost += max(0, round(quiet / self.tick) - 1)

    def _drop_time(self, t: float, detail: str) -> None:
        self.stats.dropped += 1
        self._event(t, Kind.bad_timestamp.name, (), detail)

    def _event(self, t: float, kind: str, streams: tuple[str, ...], detail: str) -> None:
        self.stats.events[kind] += 1
        self.events.append(IntegrityEvent(t, kind, streams, detail))
