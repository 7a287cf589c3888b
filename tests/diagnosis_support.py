"""Shared helpers of the diagnosis tests: real plant runs as frames, sessions, manipulations."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from functools import cache

import numpy as np

from pywinch import _core
from pywinch.dbc import default_dbc
from pywinch.diagnosis.design import load_calibration, load_design
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.replay import ReplayResult, replay
from pywinch.diagnosis.session import DiagnosisSession, Frame
from pywinch.hil import build_node
from pywinch.plant import Scenario, load_scenario

ONSETS = {
    "rs_increase": ("f1", 15.0),
    "gear_friction": ("f9", 12.0),
    "wire_wear": ("f11", 23.0),
    "bearing_defect": ("f5", 9.0),
    "current_sensor_bias": ("f3", 15.0),
}


def plant_frames(scenario: Scenario | str, seconds: float | None = None) -> list[Frame]:
    """Every frame the virtual winch sends for a scenario (plant timestamps), in order."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    node = build_node(sc)
    ticks = round((seconds if seconds is not None else sc.duration) / node.tick_s)
    out = node.run_unpaced(ticks, True)
    t, ids, lens, data = out["time"], out["id"], out["len"], out["data"]
    return [
        (float(t[k]), int(ids[k]), bytes(data[k, : int(lens[k])]))
        for k in range(len(t))
        if not bool(out["is_extended"][k])
    ]


def session(record: bool = False) -> DiagnosisSession:
    """A session with the shipped design and calibration on the default DBC."""
    return DiagnosisSession(
        default_dbc(), load_design(), load_calibration(), nominal_model(), record=record
    )


def run(frames: list[Frame], record: bool = False) -> ReplayResult:
    """Replay frames through a fresh session."""
    return replay(session(record), frames)


@cache
def healthy_frames(seconds: float = 20.0) -> tuple[Frame, ...]:
    """A healthy default run (seed 0)."""
    return tuple(plant_frames("healthy", seconds))


def raised(result: ReplayResult) -> list[float]:
    """Times of the alarms raised."""
    return [e.time for e in result.events if e.kind == "raised"]


def drop_ids(frames: list[Frame], frame_id: int, t0: float, t1: float) -> list[Frame]:
    """Remove one message between t0 and t1 (a silent sensor node)."""
    return [f for f in frames if not (f[1] == frame_id and t0 <= f[0] < t1)]


def shuffle_pairs(frames: list[Frame], every: int, rng: np.random.Generator) -> list[Frame]:
    """Swap neighbouring frames now and then (reordering on the way)."""
    out = list(frames)
    for k in range(1, len(out) - 1, every):
        j = k + int(rng.integers(0, 3))
        if j < len(out):
            out[k], out[j] = out[j], out[k]
    return out


def stall(frames: list[Frame], t0: float, length: float, catch_up: float) -> list[Frame]:
    """Every node's frames from t0 on held up for ``length`` s and then sent in order as fast
    as the sender catches up (``catch_up`` s per second of plant time; 0: one burst), as a
    virtual winch or a gateway whose computer stalled delivers them: late, none lost."""
    return [
        (max(t, t0 + length + (t - t0) * catch_up) if t >= t0 else t, fid, data)
        for t, fid, data in frames
    ]


def assert_residuals_as_in(result: ReplayResult, frames: list[Frame], after: float) -> None:
    """Every window mean after ``after`` within 1 % of a healthy σ of the run on ``frames``."""
    sigma = {r: c.sigma for r, c in load_calibration().residuals.items()}
    reference = {round(w.time, 3): w.raw for w in run(frames, record=True).windows}
    compared = 0
    for w in result.windows:
        if w.time > after and round(w.time, 3) in reference:
            for r, value in w.raw.items():
                assert abs(value - reference[round(w.time, 3)][r]) < 0.01 * sigma[r], (w.time, r)
                compared += 1
    assert compared > 100


#: The longest a live test waits for its condition (wall seconds): a bound on a hang, never
#: a measure of speed (on a quiet machine the conditions hold within seconds).
LIVE_LIMIT_S = 600.0


class Until:
    """A live loop's ``should_stop``: true once ``condition()`` holds; an AssertionError
    (naming ``what``) after :data:`LIVE_LIMIT_S` of wall time without it, instead of a hang.

    Live tests wait on what must happen (every frame the plant sent received, an alarm
    raised), not on wall-clock windows: a loaded machine runs the plant and the service
    late, not differently."""

    def __init__(self, condition: Callable[[], bool], what: str) -> None:
        self.condition = condition
        self.what = what
        self.deadline = time.monotonic() + LIVE_LIMIT_S

    def __call__(self) -> bool:
        if self.condition():
            return True
        if time.monotonic() > self.deadline:
            raise AssertionError(f"not within {LIVE_LIMIT_S:.0f} s: {self.what}")
        return False


class Drained:
    """Counts the frames a live loop receives (``on_frame``); ``done(nodes)`` says when
    every frame the plant nodes sent has been received: however far behind a loaded machine
    left the service, it ends on the plant's last frame, not on the plant's thread ending
    with frames still queued."""

    def __init__(self) -> None:
        self.received = 0

    def on_frame(self, msg: object) -> None:
        """The live loop's ``on_frame`` hook."""
        self.received += 1

    def done(self, nodes: Iterable[_core.PlantNode]) -> bool:
        """Every frame the nodes sent so far has been received."""
        return self.received >= sum(int(node.stats()["frames_sent"]) for node in nodes)
