"""Streaming replay (issue 15): a log read piece by piece gives exactly what the whole log
gives, whatever the pieces' sizes and wherever they are cut (mid-tick, at a bus gap, at a
log segment, at a bad timestamp, at a malformed line), for candump, .gz, ASC and BLF logs.

The reference is the whole-log path: every frame read into memory and replayed at once
(:func:`pywinch.diagnosis.replay.replay` on the list: the numpy fast path on one block when
the log is clean, frame by frame when it is not), as ``pywinch replay`` did before.
"""

from __future__ import annotations

import argparse
import gzip
import itertools
import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pywinch.dbc import default_dbc
from pywinch.diagnosis.bulk import CleanStream, assemble_clean
from pywinch.diagnosis.config import build_session
from pywinch.diagnosis.logframes import candump_frames, lines_of
from pywinch.diagnosis.replay import (
    LogProblems,
    ReplayResult,
    _ignored,
    frames_from_log,
    replay,
    replay_log,
)
from pywinch.logs.arrays import FrameArrays, candump_chunks, frame_arrays
from tests.diagnosis_support import plant_frames

FILES = argparse.Namespace(dbc=None, design=None, calibration=None, config=None, time_scale=1.0)


def _simulate(scenario: str, out: Path, seconds: float = 20.0) -> Path:
    cmd = [sys.executable, "-m", "pywinch", "simulate", scenario, "-o", str(out)]
    done = subprocess.run([*cmd, "--duration", str(seconds)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def where(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("streaming")


@pytest.fixture(scope="module")
def bias_log(where: Path) -> Path:
    return _simulate("current_sensor_bias", where / "bias.log")


def whole(log: Path) -> ReplayResult:
    """The whole-log path: every frame in memory, replayed at once."""
    session, _ = build_session(FILES, record=True)
    problems = LogProblems()
    result = replay(session, list(frames_from_log(log, problems)))
    result.problems = problems
    return result


def what(result: ReplayResult) -> dict[str, Any]:
    """Everything a replay reports: events, windows, summaries, problems, injections."""
    return {
        "events": [
            (
                e.time,
                e.kind,
                e.residuals,
                e.isolation.outcome_name,
                e.isolation.candidates,
                e.sensors,
                e.isolation.ranking_record(),
            )
            for e in result.events
        ],
        "windows": [
            (w.time, w.features, w.raw, w.cusum, w.above, w.suspended) for w in result.windows
        ],
        "summary": result.summary(),
        "residuals": [result.residual_summary(r) for r in result.residuals],
        "problems": (
            result.problems.malformed,
            result.problems.error_frames,
            result.problems.backwards,
            result.problems.backwards_lines,
        ),
        "injections": result.injections,
        "stats": (result.stats.lost, result.stats.invalid, result.stats.late),
        "times": (result.log_start, result.time_offset, result.frames, result.samples),
    }


def assert_streams_like_the_whole(log: Path, chunks: list[int]) -> ReplayResult:
    ref = what(whole(log))
    for chunk in chunks:
        streamed = replay_log(log, FILES, chunk=chunk)
        assert what(streamed) == ref, (log.name, chunk)
    return streamed


def line_offset(log: Path, line: int) -> int:
    """The byte offset of 1-based line ``line``: a chunk of this many bytes (+1) ends just
    before it (the reader cuts pieces at the last newline)."""
    data = log.read_bytes()
    pos = 0
    for _ in range(line - 1):
        pos = data.index(b"\n", pos) + 1
    return pos


# ---- the file replay: every kind of boundary ------------------------------------------------


def test_a_clean_log_streams_like_the_whole_log_for_any_piece_size(bias_log: Path) -> None:
    result = assert_streams_like_the_whole(bias_log, [1 << 22, 1 << 16, 9_999])
    assert result.fast and [e for e in result.events if e.kind == "raised"]


def test_pieces_of_a_few_frames(where: Path) -> None:
    log = _simulate("healthy", where / "short.log", 3.0)
    for chunk in (333, 777):  # some 9 and 21 frames a piece
        assert assert_streams_like_the_whole(log, [chunk]).fast


def test_pieces_cut_mid_tick(bias_log: Path) -> None:
    lines = bias_log.read_bytes().split(b"\n")
    half = len(lines) // 2
    drive = next(k for k, ln in enumerate(lines[half:], half) if b" 101#" in ln)
    # the first piece ends after the tick's first frame; the next ones (of the same size,
    # not a multiple of a tick's bytes) end anywhere in a tick
    assert_streams_like_the_whole(bias_log, [line_offset(bias_log, drive + 2) + 1])


def test_pieces_cut_at_a_bus_gap(bias_log: Path, where: Path) -> None:
    lines = bias_log.read_bytes().splitlines(keepends=True)
    t = [float(ln[1:].split(b")")[0]) for ln in lines]
    keep = [ln for ln, ts in zip(lines, t, strict=True) if not 8.0 <= ts < 8.6]
    log = where / "gap.log"
    log.write_bytes(b"".join(keep))
    at = next(k for k, ln in enumerate(keep, 1) if float(ln[1:].split(b")")[0]) >= 8.6)
    result = assert_streams_like_the_whole(log, [line_offset(log, at) + 1, 1 << 22])
    assert not result.fast  # the gap is the frame path's to report
    assert any(e.kind == "bus_gap" for e in result.events)


def test_pieces_cut_at_a_log_segment(bias_log: Path, where: Path) -> None:
    log = where / "joined.log"
    log.write_bytes(bias_log.read_bytes() + bias_log.read_bytes())  # cat a.log a.log
    at = len(bias_log.read_bytes().splitlines()) + 1
    result = assert_streams_like_the_whole(log, [line_offset(log, at) + 1, 1 << 16])
    assert any(e.kind == "log_segment" for e in result.events)


def test_pieces_cut_at_a_bad_timestamp(bias_log: Path, where: Path) -> None:
    lines = bias_log.read_bytes().splitlines(keepends=True)
    at = len(lines) // 3
    _, rest = lines[at].split(b")", 1)
    lines[at] = b"(1000000000.000000" + b")" + rest  # one corrupt timestamp
    log = where / "badstamp.log"
    log.write_bytes(b"".join(lines))
    for chunk in (line_offset(log, at + 1) + 1, line_offset(log, at + 2) + 1):
        assert_streams_like_the_whole(log, [chunk])
    assert not replay_log(log, FILES).fast


def test_pieces_cut_at_malformed_lines_keep_the_fast_path(bias_log: Path, where: Path) -> None:
    lines = bias_log.read_bytes().splitlines(keepends=True)
    quarter = len(lines) // 4
    for k in (5, quarter, len(lines) // 2, len(lines) - 1):
        lines.insert(k, b"garbage from a serial console\n")
    log = where / "garbage.log"
    log.write_bytes(b"".join(lines) + b"(12.0 truncated")  # and no final newline
    result = assert_streams_like_the_whole(log, [line_offset(log, quarter + 1) + 1, 1 << 22])
    assert result.fast and result.problems.malformed == 5


def test_a_lost_frame_sends_the_whole_log_frame_by_frame(bias_log: Path, where: Path) -> None:
    lines = bias_log.read_bytes().splitlines(keepends=True)
    lost = next(k for k in range(len(lines) * 3 // 4, len(lines)) if b" 101#" in lines[k])
    log = where / "lost.log"
    log.write_bytes(b"".join(lines[:lost] + lines[lost + 1 :]))
    result = assert_streams_like_the_whole(log, [1 << 16, line_offset(log, lost) + 1])
    assert not result.fast and result.stats.lost > 0


def test_compressed_asc_and_blf_logs_stream_like_the_whole(bias_log: Path, where: Path) -> None:
    gz = where / "bias.log.gz"
    gz.write_bytes(gzip.compress(bias_log.read_bytes()))
    for log in (
        gz,
        _simulate("current_sensor_bias", where / "bias.asc", 12.0),
        _simulate("current_sensor_bias", where / "bias.blf", 12.0),
    ):
        result = assert_streams_like_the_whole(log, [1 << 22, 20_000])
        assert result.fast, log.name


def test_without_the_windows_the_residual_summary_is_the_same(bias_log: Path) -> None:
    kept = replay_log(bias_log, FILES, record=True)
    passed = replay_log(bias_log, FILES, record=False)
    assert kept.windows and not passed.windows
    assert [passed.residual_summary(r) for r in passed.residuals] == [
        kept.residual_summary(r) for r in kept.residuals
    ]
    assert passed.summary() == kept.summary()


# ---- the reader and the assembly, split anywhere ---------------------------------------------


@cache
def _clean_arrays() -> FrameArrays:
    return frame_arrays(plant_frames("current_sensor_bias", 1.5))


def _pieces(fa: FrameArrays, cuts: list[int]) -> list[FrameArrays]:
    edges = sorted({0, len(fa.time), *(c % (len(fa.time) + 1) for c in cuts)})
    return [
        FrameArrays(fa.time[a:b], fa.frame_id[a:b], fa.length[a:b], fa.payload[a:b])
        for a, b in itertools.pairwise(edges)
    ]


@cache
def _fast_path_setup() -> tuple[set[int], float]:
    """The identifiers the fast path skips and the integrity stage's longest silence."""
    session, _ = build_session(FILES)
    return _ignored(session), session.diag.integrity.gap


def _reference(fa: FrameArrays) -> Any:
    return assemble_clean(default_dbc(), fa, *_fast_path_setup())


def _streamed(fa: FrameArrays, cuts: list[int]) -> tuple[bool, list[Any]]:
    stream = CleanStream(default_dbc(), *_fast_path_setup())
    blocks = [stream.push(p) for p in _pieces(fa, cuts)] + [stream.finish()]
    return stream.clean, [b for b in blocks if b is not None]


def _joined(blocks: list[Any]) -> dict[str, np.ndarray]:
    out = {"time": np.concatenate([b.time for b in blocks])}
    for part in ("payloads", "slow", "quality"):
        for name in blocks[0].__dict__[part]:
            out[f"{part}.{name}"] = np.concatenate([b.__dict__[part][name] for b in blocks])
    return out


def _dirty(fa: FrameArrays, how: int, at: int) -> FrameArrays:
    """``fa`` made unclean (or not) in one of several ways at frame ``at``."""
    n = len(fa.time)
    k = at % (n - 2) + 1
    t, ids, lens, pay = fa.time.copy(), fa.frame_id.copy(), fa.length.copy(), fa.payload.copy()
    if how == 0:  # a frame lost
        keep = np.arange(n) != k
        return FrameArrays(t[keep], ids[keep], lens[keep], pay[keep])
    if how == 1:  # two frames swapped
        order = np.arange(n)
        order[[k, k + 1]] = order[[k + 1, k]]
        return FrameArrays(t[order], ids[order], lens[order], pay[order])
    if how == 2:  # a bus gap from frame k on
        t[k:] += 0.5
    elif how == 3:  # a corrupt timestamp
        t[k] = np.nan if at % 2 else t[k] + 1e9
    elif how == 4:  # a wrong length
        lens[k] = 3
    elif how == 5:  # a foreign identifier
        ids[k] = 0x7EE
    elif how == 6:  # time going back
        t[k:] -= 0.25
    return FrameArrays(t, ids, lens, pay)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 10**6), max_size=40))
def test_the_assembly_over_any_split_is_the_whole_logs(cuts: list[int]) -> None:
    fa = _clean_arrays()
    ref = _reference(fa)
    assert ref is not None
    clean, blocks = _streamed(fa, cuts)
    assert clean
    joined, expected = _joined(blocks), _joined([ref])
    assert joined.keys() == expected.keys()
    for name, values in expected.items():
        assert np.array_equal(joined[name], values), name
        assert joined[name].dtype == values.dtype


@settings(max_examples=80, deadline=None)
@given(
    st.integers(0, 7),
    st.integers(0, 10**6),
    st.lists(st.integers(0, 10**6), max_size=12),
)
def test_the_assembly_gives_up_over_any_split_exactly_when_the_whole_log_does(
    how: int, at: int, cuts: list[int]
) -> None:
    fa = _dirty(_clean_arrays(), how, at)
    ref = _reference(fa)
    clean, blocks = _streamed(fa, cuts)
    assert clean == (ref is not None), how
    if ref is not None:
        for name, values in _joined([ref]).items():
            assert np.array_equal(_joined(blocks)[name], values), name


@settings(max_examples=40, deadline=None)
@given(st.integers(40, 5000), st.integers(40, 3000))
def test_the_reader_pieces_make_the_file(small_log: Path, chunk: int, piece: int) -> None:
    log = small_log
    problems = LogProblems()

    def lines(data: bytes, first: int) -> FrameArrays:
        return frame_arrays(list(candump_frames(lines_of(data), first, problems)))

    def parsed(fa: FrameArrays, first: int) -> None:
        problems.times_seen(first, fa.time)

    parts = [fa for fa, _ in candump_chunks(log, lines, chunk, piece, parsed)]
    ref_problems = LogProblems()
    ref = frame_arrays(list(frames_from_log(log, ref_problems)))
    for name in ("time", "frame_id", "length", "payload"):
        got = np.concatenate([getattr(p, name) for p in parts])
        assert np.array_equal(got, getattr(ref, name)), name
    assert (problems.malformed, problems.backwards, problems.backwards_lines) == (
        ref_problems.malformed,
        ref_problems.backwards,
        ref_problems.backwards_lines,
    )


@pytest.fixture(scope="module")
def small_log(where: Path) -> Path:
    """A short candump log with a malformed line, a backwards time and no final newline."""
    frames = plant_frames("healthy", 0.05)
    lines = [
        f"({t:.6f}) vcan0 {fid:03X}#{data.hex().upper()}\n".encode() for t, fid, data in frames
    ]
    lines.insert(7, b"not a frame\n")
    lines.insert(30, b"(0.000100) vcan0 101#00\n")
    path = where / "small.log"
    path.write_bytes(b"".join(lines).rstrip(b"\n"))
    return path
