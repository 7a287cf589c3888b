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

__all__ = ["assemble_clean"]


def _contiguous(counters: npt.NDArray[np.int64], bits: int) -> bool:
    if len(counters) < 2:
        return True
    step = np.diff(counters) % (1 << bits)
    return bool((step == 1).all())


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
    k = np.arange(n)
    idx = np.searchsorted(dk, k, side="right") - 1
    before = idx < 0
    idx0 = np.clip(idx, 0, len(dk) - 1)
    idx1 = np.clip(idx + 1, 0, len(dk) - 1)
    k0, k1 = dk[idx0], dk[idx1]
    has_next = (idx + 1 < len(dk)) & ~before
    ok = has_next & (k1 > k0)
    w = np.where(ok, (k - k0) / np.where(ok, k1 - k0, 1), 0.0)
    slow: dict[str, npt.NDArray[np.float64]] = {}
    for sig, values in dec.items():
        if sig.endswith("_counter"):
            continue
        a = np.where(before, values[0], values[idx0])
        b = np.where(before, values[0], np.where(has_next, values[idx1], values[idx0]))
        slow[sig] = a + w * (b - a)
    q_slow = np.where(~before & (k == k0), FRESH, HELD).astype(np.uint8)
    quality = {s: np.full(n, FRESH, dtype=np.uint8) for s in (*DRIVE_GROUP, *SAME_RATE)}
    quality[SLOW[0]] = q_slow
    payloads = {s: streams[s][1] for s in (*DRIVE_GROUP, *SAME_RATE)}
    return Block(time=t.copy(), payloads=payloads, slow=slow, quality=quality)
