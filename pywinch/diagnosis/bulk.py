"""Offline fast path: a whole clean log assembled into sample blocks with numpy.

The frame-by-frame assembler (assembly.py) costs a few microseconds of Python per frame.
For a long log whose sensor streams are clean — every counter advances by one, the drive's
three messages and the same-rate streams have one frame per sample, frames of a tick in
order — the same samples can be built with array operations: the k-th frame of each stream
is the k-th sample, and the depth is interpolated at the sample times with the same
arithmetic as the assembler. ``assemble_clean`` returns ``None`` as soon as a log is not
clean (lost, duplicated or reordered frames, a silent node, wrong lengths, payload-mass
changes or acknowledges in the log); the caller then uses the frame-by-frame path, so both
paths give the same samples and therefore the same alarms (tested).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from cantools.database.can import Database

from pywinch.dbc import cycle_time_s
from pywinch.diagnosis.assembly import (
    DRIVE_GROUP,
    FRESH,
    HELD,
    SAME_RATE,
    SLOW,
    Block,
    _counter_layout,
    stream_timeout,
)
from pywinch.diagnosis.decoder import MessageDecoder
from pywinch.logs.arrays import FrameArrays

__all__ = ["CleanStream", "assemble_clean"]


def _contiguous(counters: npt.NDArray[np.int64], bits: int) -> bool:
    if len(counters) < 2:
        return True
    step = np.diff(counters) % (1 << bits)
    return bool((step == 1).all())


def _on_grid(
    k: npt.NDArray[np.int64],
    dk: npt.NDArray[np.int64],
    values: dict[str, npt.NDArray[np.float64]],
) -> tuple[dict[str, npt.NDArray[np.float64]], npt.NDArray[np.uint8]]:
    """The slow (depth) signals on the sample grid ``k``: linear between the ticks ``dk``
    their frames fell on, held at the first value before it and at the last after it;
    and their quality (FRESH on a tick a frame fell on, else HELD)."""
    idx = np.searchsorted(dk, k, side="right") - 1
    before = idx < 0
    idx0 = np.clip(idx, 0, len(dk) - 1)
    idx1 = np.clip(idx + 1, 0, len(dk) - 1)
    k0, k1 = dk[idx0], dk[idx1]
    has_next = (idx + 1 < len(dk)) & ~before
    ok = has_next & (k1 > k0)
    w = np.where(ok, (k - k0) / np.where(ok, k1 - k0, 1), 0.0)
    slow: dict[str, npt.NDArray[np.float64]] = {}
    for sig, v in values.items():
        a = np.where(before, v[0], v[idx0])
        b = np.where(before, v[0], np.where(has_next, v[idx1], v[idx0]))
        slow[sig] = a + w * (b - a)
    return slow, np.where(~before & (k == k0), FRESH, HELD).astype(np.uint8)


def assemble_clean(
    db: Database, fa: FrameArrays, ignore_ids: set[int], max_gap: float = math.inf
) -> Block | None:
    """All samples of a clean log as one block, or None (use the frame-by-frame path).

    ``max_gap``: the longest silence of the bus [s of timestamps] the integrity stage lets
    pass without a word (integrity.py): a log with a longer one, or with a timestamp that
    is not finite or goes back, takes the frame path, which reports it."""
    if len(fa.time) == 0 or not np.all(np.isfinite(fa.time)):
        return None
    steps = np.diff(fa.time)
    if np.any(steps < 0) or (len(steps) and float(steps.max()) > max_gap):
        return None
    streams = {}
    for name in (*DRIVE_GROUP, *SAME_RATE, *SLOW):
        msg = db.get_message_by_name(name)
        sel = fa.frame_id == msg.frame_id
        if np.any(fa.length[sel] != msg.length):
            return None
        start, bits = _counter_layout(msg)
        pay = fa.payload[sel]
        counters = ((pay >> np.uint64(start)) & np.uint64((1 << bits) - 1)).astype(np.int64)
        if not _contiguous(counters, bits):
            return None
        streams[name] = (fa.time[sel], pay, np.flatnonzero(sel))
    known = {db.get_message_by_name(n).frame_id for n in streams} | ignore_ids
    if not np.isin(fa.frame_id, list(known)).all():
        return None  # other identifiers may carry commands that change the state
    n = len(streams[DRIVE_GROUP[0]][0])
    if n == 0 or any(len(streams[s][0]) != n for s in (*DRIVE_GROUP, *SAME_RATE)):
        return None
    t = streams[DRIVE_GROUP[0]][0]
    first_pos = streams[DRIVE_GROUP[0]][2]
    for s in (*DRIVE_GROUP[1:], *SAME_RATE):
        ts, _, pos = streams[s]
        # One frame per tick, in the same tick as the drive's sample and after it.
        if not np.array_equal(ts, t) or np.any(pos < first_pos):
            return None
    if n > 1 and np.any(pos[:-1] > first_pos[1:]):
        return None
    dt, dpay, dpos = streams[SLOW[0]]
    if len(dt) == 0:
        return None
    msg = db.get_message_by_name(SLOW[0])
    _, bits = _counter_layout(msg)
    # The drive sample each depth frame arrived in: the last one completed before it (the
    # assembler interpolates over sample indices, and counts its timeout in them).
    done = np.maximum.reduce([streams[name][2] for name in DRIVE_GROUP])
    dk = np.searchsorted(done, dpos, side="left") - 1
    drive_cycle = cycle_time_s(db.get_message_by_name(DRIVE_GROUP[0])) or 0.001
    ticks = round(stream_timeout(cycle_time_s(msg) or 0.01, bits) / drive_cycle)
    if dk[0] > ticks or (len(dk) > 1 and np.diff(dk).max() > ticks):
        return None  # a depth outage: the frame path marks it LOST
    dec = MessageDecoder(msg).decode(dpay)
    values = {sig: v for sig, v in dec.items() if not sig.endswith("_counter")}
    slow, q_slow = _on_grid(np.arange(n), dk, values)
    quality = {s: np.full(n, FRESH, dtype=np.uint8) for s in (*DRIVE_GROUP, *SAME_RATE)}
    quality[SLOW[0]] = q_slow
    payloads = {s: streams[s][1] for s in (*DRIVE_GROUP, *SAME_RATE)}
    return Block(time=t.copy(), payloads=payloads, slow=slow, quality=quality)


_MAIN = (*DRIVE_GROUP, *SAME_RATE)
_TAIL = _MAIN[-1]  # the stream whose frame of a tick must come before the next tick's drive
_NO_I64 = np.zeros(0, dtype=np.int64)
_NO_F64 = np.zeros(0, dtype=np.float64)
_NO_U64 = np.zeros(0, dtype=np.uint64)


class CleanStream:
    """:func:`assemble_clean` chunk by chunk: a log's frames pushed as consecutive pieces of
    any size (down to one frame), the same samples out, block by block, in constant memory.

    ``push`` returns the samples it can complete (None: none yet); ``finish`` the rest.
    ``clean`` turns False as soon as the log is certain not to be clean (then the caller
    replays it frame by frame from the start; nothing more is returned). The blocks
    concatenated are exactly :func:`assemble_clean`'s block of the whole log, value for
    value (tested), with one difference: a depth stream silent past its timeout at the end
    of the log, which :func:`assemble_clean` holds, makes the stream unclean (the frame
    path marks it LOST, as live), so that no more than a timeout of samples waits.

    State carried from piece to piece: the last timestamp and each stream's last counter,
    the frames of a tick not yet complete (only those of the last timestamp: an older
    incomplete tick can never complete), the samples waiting for the next depth frame to
    interpolate towards, and the depth frames they interpolate between.
    """

    def __init__(self, db: Database, ignore_ids: set[int], max_gap: float = math.inf) -> None:
        self.clean = True
        self._max_gap = max_gap
        self._msgs = {name: db.get_message_by_name(name) for name in (*_MAIN, *SLOW)}
        self._layout = {name: _counter_layout(m) for name, m in self._msgs.items()}
        ids = {m.frame_id for m in self._msgs.values()} | ignore_ids
        self._known = np.array(sorted(ids), dtype=np.int64)
        depth = self._msgs[SLOW[0]]
        self._depth = MessageDecoder(depth)
        drive_cycle = cycle_time_s(self._msgs[DRIVE_GROUP[0]]) or 0.001
        bits = self._layout[SLOW[0]][1]
        self._ticks = round(stream_timeout(cycle_time_s(depth) or 0.01, bits) / drive_cycle)
        self._frames = 0  # frames pushed (the global position of the next one)
        self._last_time: float | None = None
        self._last_counter: dict[str, int] = {}
        # main streams' frames from sample ``_samples`` on: (time, payload, position)
        self._pend = {s: (_NO_F64, _NO_U64, _NO_I64) for s in _MAIN}
        self._samples = 0  # samples with every main stream's frame
        self._drive_done = 0  # samples with the drive group's frames
        self._tail_pos = -1  # position of the tail stream's frame of the last sample
        # samples from ``_emitted`` to ``_samples``: complete, waiting for a depth frame
        self._emitted = 0
        self._ready_t = _NO_F64
        self._ready_pay = {s: _NO_U64 for s in _MAIN}
        # the depth frames the waiting samples interpolate between: sample index, values
        self._dk = _NO_I64
        self._dvals: dict[str, npt.NDArray[np.float64]] = {}
        self._depth_frames = 0

    def _reject(self) -> None:
        self.clean = False
        self._pend = {}
        self._ready_pay = {}
        self._dvals = {}

    def push(self, fa: FrameArrays) -> Block | None:
        """The next piece of the log; the samples completed by it, if any."""
        if self.clean and len(fa.time) and not self._take(fa):
            self._reject()
        return self._emit(final=False) if self.clean else None

    def finish(self) -> Block | None:
        """The end of the log: the samples still waiting (``clean`` says if it was)."""
        if self.clean and (
            self._frames == 0
            or self._samples == 0
            or self._depth_frames == 0
            or any(len(p[0]) for p in self._pend.values())
        ):
            self._reject()  # no sample, no depth, or streams of different lengths
        return self._emit(final=True) if self.clean else None

    def _take(self, fa: FrameArrays) -> bool:
        """Check and file one piece; False: the log is not clean."""
        t = fa.time
        if not np.all(np.isfinite(t)):
            return False
        steps = np.diff(t, prepend=t[0] if self._last_time is None else self._last_time)
        if np.any(steps < 0) or float(steps.max()) > self._max_gap:
            return False
        if not np.isin(fa.frame_id, self._known).all():
            return False  # other identifiers may carry commands that change the state
        base = self._frames
        self._frames += len(t)
        self._last_time = float(t[-1])
        pieces = {}
        for name, msg in self._msgs.items():
            sel = fa.frame_id == msg.frame_id
            if np.any(fa.length[sel] != msg.length):
                return False
            start, bits = self._layout[name]
            pay = fa.payload[sel]
            counters = ((pay >> np.uint64(start)) & np.uint64((1 << bits) - 1)).astype(np.int64)
            if len(counters):
                last = self._last_counter.get(name)
                seq = counters if last is None else np.concatenate(([last], counters))
                if not _contiguous(seq, bits):
                    return False
                self._last_counter[name] = int(counters[-1])
            pieces[name] = (t[sel], pay, np.flatnonzero(sel) + base)
        for s in _MAIN:
            old, new = self._pend[s], pieces[s]
            self._pend[s] = tuple(  # type: ignore[assignment]
                np.concatenate((a, b)) if len(a) else b for a, b in zip(old, new, strict=True)
            )
        return self._take_depth(*pieces[SLOW[0]]) and self._match()

    def _take_depth(
        self,
        times: npt.NDArray[np.float64],
        pay: npt.NDArray[np.uint64],
        pos: npt.NDArray[np.int64],
    ) -> bool:
        """The depth frames of a piece: the drive sample each arrived in (the last one
        completed before it), against the timeout; kept for the interpolation."""
        drive = [self._pend[s][2] for s in DRIVE_GROUP]
        have = min(len(p) for p in drive)  # from sample self._samples on
        first = self._drive_done - self._samples  # the samples newly drive-complete
        done = np.maximum.reduce([p[first:have] for p in drive])
        before = self._drive_done
        self._drive_done = self._samples + have
        if len(pos):
            dk = before + np.searchsorted(done, pos, side="left") - 1
            last = self._dk[-1:] if len(self._dk) else _NO_I64
            if self._depth_frames == 0 and dk[0] > self._ticks:
                return False  # the first depth frame comes too late: the frame path
            seq = np.concatenate((last, dk))
            if len(seq) > 1 and np.diff(seq).max() > self._ticks:
                return False  # a depth outage: the frame path marks it LOST
            values = self._depth.decode(pay)
            for sig, v in values.items():
                if not sig.endswith("_counter"):
                    old = self._dvals.get(sig, _NO_F64)
                    self._dvals[sig] = np.concatenate((old, v)) if len(old) else v
            self._dk = np.concatenate((self._dk, dk)) if len(self._dk) else dk
            self._depth_frames += len(pos)
        # an outage still going on (or a first depth frame that can only come too late)
        last_dk = int(self._dk[-1]) if len(self._dk) else 0
        return self._drive_done - 1 - last_dk <= self._ticks

    def _match(self) -> bool:
        """Frames of complete samples out of the pending ones, checked as
        :func:`assemble_clean` checks them."""
        m = min(len(p[0]) for p in self._pend.values())
        t, _, first_pos = (a[:m] for a in self._pend[DRIVE_GROUP[0]])
        for s in _MAIN[1:]:
            ts, _, pos = self._pend[s]
            if not np.array_equal(ts[:m], t) or np.any(pos[:m] < first_pos):
                return False
        if m:
            tail = self._pend[_TAIL][2][:m]
            if np.any(np.concatenate(([self._tail_pos], tail[:-1])) > first_pos):
                return False
            self._tail_pos = int(tail[-1])
            self._ready_t = np.concatenate((self._ready_t, t))
            for s in _MAIN:
                self._ready_pay[s] = np.concatenate((self._ready_pay[s], self._pend[s][1][:m]))
                self._pend[s] = tuple(a[m:] for a in self._pend[s])  # type: ignore[assignment]
            self._samples += m
        # A tick still incomplete completes only with frames of the last timestamp.
        return all(not len(p[0]) or p[0][0] == self._last_time for p in self._pend.values())

    def _emit(self, final: bool) -> Block | None:
        """The waiting samples whose depth interpolation is settled (every one: at the end)."""
        end = (
            self._samples
            if final
            else min(self._samples, int(self._dk[-1]) if len(self._dk) else 0)
        )
        if end <= self._emitted:
            return None
        n = end - self._emitted
        dk = self._dk
        slow, q_slow = _on_grid(np.arange(self._emitted, end), dk, self._dvals)
        quality = {s: np.full(n, FRESH, dtype=np.uint8) for s in _MAIN}
        quality[SLOW[0]] = q_slow
        block = Block(
            time=self._ready_t[:n].copy(),
            payloads={s: self._ready_pay[s][:n].copy() for s in _MAIN},
            slow=slow,
            quality=quality,
        )
        self._ready_t = self._ready_t[n:].copy()
        self._ready_pay = {s: v[n:].copy() for s, v in self._ready_pay.items()}
        self._emitted = end
        # keep the depth frames from the one the next waiting sample starts from
        keep = max(0, int(np.searchsorted(dk, end, side="right")) - 1)
        if keep:
            self._dk = dk[keep:].copy()
            self._dvals = {s: v[keep:].copy() for s, v in self._dvals.items()}
        return block
