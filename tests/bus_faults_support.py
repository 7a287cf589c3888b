"""The disturbances of the bus-fault matrix (tests/test_bus_faults.py), applied to the frames
of real plant runs, as the awk edits of issue 13 apply them to logs: gaps of one node or of
the whole bus, restarts (counters anew), timestamp corruption, copies, counter jumps,
reordering and joined logs. Each returns new frames; the plant runs are cached."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np

from pywinch.dbc import default_dbc
from pywinch.diagnosis.assembly import DRIVE_GROUP, SAME_RATE, SLOW, _counter_layout
from pywinch.diagnosis.replay import ReplayResult
from pywinch.diagnosis.session import Frame
from pywinch.plant import FaultEvent, load_scenario
from tests.diagnosis_support import plant_frames, run

SENSORS = (*DRIVE_GROUP, *SAME_RATE, *SLOW)
DB = default_dbc()
SENSOR_ID = {name: DB.get_message_by_name(name).frame_id for name in SENSORS}
COUNTER = {SENSOR_ID[n]: _counter_layout(DB.get_message_by_name(n)) for n in SENSORS}

#: Where the disturbances end, and the thesis faults' onset 5 s later.
DISTURBED_BY = 3.0
ONSET = DISTURBED_BY + 5.0
#: Faults injected after the disturbance: f1 (R_s x3) and f3 (+50 mA on i_a).
FAULTS = {
    "f1": ("rs_increase", FaultEvent("f1", "set", 15.6, ONSET)),
    "f3": ("current_sensor_bias", FaultEvent("f3", "offset", 0.05, ONSET)),
}
DURATION = ONSET + 1.5


@cache
def fault_frames(fault: str) -> tuple[Frame, ...]:
    """A run of the thesis scenario of ``fault`` with its onset at ``ONSET``."""
    name, event = FAULTS[fault]
    sc = dataclasses.replace(load_scenario(name), faults=[event], duration=DURATION)
    return tuple(plant_frames(sc))


@cache
def healthy(seconds: float = DURATION) -> tuple[Frame, ...]:
    """A healthy run (the default scenario's profile, seed 0)."""
    return tuple(plant_frames("healthy", seconds))


def detection(result: ReplayResult, fault: str, onset: float = ONSET) -> float | None:
    """Seconds from the onset to the first alarm raised whose candidates hold ``fault``."""
    for e in result.events:
        if e.kind in ("raised", "updated") and e.time >= onset and fault in e.isolation.candidates:
            return e.time - onset
    return None


def false_alarms(result: ReplayResult, before: float = ONSET) -> list[float]:
    """Alarms raised before the fault's onset (every one of them false)."""
    return [e.time for e in result.events if e.kind == "raised" and e.time < before]


def conditions(result: ReplayResult) -> set[str]:
    """The kinds of event reported (integrity conditions, sensor lost/restored, alarms)."""
    return {e.kind for e in result.events}


@cache
def usual_delay(fault: str) -> float:
    """The undisturbed run's detection delay."""
    delay = detection(run(list(fault_frames(fault))), fault)
    assert delay is not None
    return delay


# ---- the disturbances ----------------------------------------------------------------------
def gap(frames: list[Frame], t0: float, length: float, ids: set[int] | None = None) -> list[Frame]:
    """The frames of ``ids`` (default every frame) in [t0, t0 + length) never arrive."""
    return [f for f in frames if not (t0 <= f[0] < t0 + length and (ids is None or f[1] in ids))]


def with_counter(frame: Frame, shift: int) -> Frame:
    """A sensor frame with its rolling counter moved by ``shift``."""
    t, fid, data = frame
    start, bits = COUNTER[fid]
    payload = int.from_bytes(data.ljust(8, b"\0"), "little")
    mask = ((1 << bits) - 1) << start
    counter = (((payload & mask) >> start) + shift) % (1 << bits)
    payload = (payload & ~mask) | (counter << start)
    return (t, fid, payload.to_bytes(8, "little")[: len(data)])


def restart(
    frames: list[Frame], t0: float, down: float, ids: set[int] | None = None
) -> list[Frame]:
    """Nodes (default all) silent for ``down`` s from t0, then back with counters from 0."""
    out: list[Frame] = []
    first: dict[int, int] = {}
    for f in gap(frames, t0, down, ids):
        if f[0] >= t0 + down and f[1] in COUNTER and (ids is None or f[1] in ids):
            start, bits = COUNTER[f[1]]
            c = (int.from_bytes(f[2].ljust(8, b"\0"), "little") >> start) & ((1 << bits) - 1)
            shift = first.setdefault(f[1], -c)
            f = with_counter(f, shift)
        out.append(f)
    return out


def counter_jump(frames: list[Frame], t0: float, fid: int, jump: int) -> list[Frame]:
    """One node's counter jumps ahead by ``jump`` at t0, with no frame missing."""
    return [with_counter(f, jump) if f[0] >= t0 and f[1] == fid else f for f in frames]


def bad_time(frames: list[Frame], t0: float, value: float) -> list[Frame]:
    """One frame's timestamp corrupt (its time + ``value``; inf as such)."""
    k = next(i for i, f in enumerate(frames) if f[0] >= t0)
    out = list(frames)
    t, fid, data = out[k]
    out[k] = (value if math.isinf(value) else t + value, fid, data)
    return out


def clock_step(frames: list[Frame], t0: float, step: float) -> list[Frame]:
    """Every timestamp from t0 on moved by ``step`` (a clock set forward or back)."""
    return [(t + step, fid, d) if t >= t0 else (t, fid, d) for t, fid, d in frames]


def repeat_block(frames: list[Frame], t0: float, length: float, times: int) -> list[Frame]:
    """The log lines of [t0, t0 + length) repeated ``times`` times after themselves."""
    block = [f for f in frames if t0 <= f[0] < t0 + length]
    k = next(i for i, f in enumerate(frames) if f[0] >= t0 + length)
    return frames[:k] + block * times + frames[k:]


def replay_alongside(frames: list[Frame], t0: float, length: float, times: int) -> list[Frame]:
    """The sensor frames of [t0 - length, t0) sent again ``times`` times alongside the live
    stream from t0 on, with fresh timestamps (an attacker's or a faulty gateway's replay)."""
    old = [f for f in frames if t0 - length <= f[0] < t0 and f[1] in COUNTER]
    extra = [
        (t + length * (1 + k) + 1e-6 * (k + 1), fid, d) for k in range(times) for t, fid, d in old
    ]
    return sorted(frames + extra, key=lambda f: f[0])


def reorder(
    frames: list[Frame], t0: float, length: float, seed: int, spread: int = 1
) -> list[Frame]:
    """Every third frame of [t0, t0 + length) swapped with one up to ``spread`` later (each
    frame moved once at most: a frame swapped forward is not swapped again)."""
    rng = np.random.default_rng(seed)
    out = list(frames)
    idx = [i for i, f in enumerate(out) if t0 <= f[0] < t0 + length]
    moved: set[int] = set()
    for i in idx[::3]:
        j = i + int(rng.integers(1, 1 + spread))
        if j < len(out) and i not in moved:
            out[i], out[j] = out[j], out[i]
            moved.add(j)
    return out


def joined(first: list[Frame], second: list[Frame]) -> list[Frame]:
    """Two logs joined with ``cat``: the second starts at an earlier time, counters anew."""
    return first + second
