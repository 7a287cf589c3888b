"""Every wrong input is one line naming the file (and line or key) and the problem, exit
status 2, never a traceback, and never a silent non-decision (issue 13, item 3).

Each case of the issue is reproduced here through the command line (``main``), the same
way a technician meets it; the fuzz tests at the end feed arbitrary bytes and arbitrary
TOML/JSON values to every kind of input file.
"""

from __future__ import annotations

import argparse
import copy
import gzip
import io
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pywinch.cli.main import _COMMANDS, build_parser, main
from pywinch.diagnosis.design import default_calibration_path, default_design_path
from pywinch.jsonl import print_json_record
from pywinch.logs.arrays import candump_arrays, frame_bytes
from pywinch.logs.reader import read_log
from pywinch.logs.writer import open_writer

DATA = Path(__file__).parent / "data"
LOG = DATA / "plant-f3.log"
HEALTHY = DATA / "plant-healthy.log"
DBC = Path(__file__).parents[1] / "dbc" / "winch.dbc"


def _fails(capsys: pytest.CaptureFixture[str], argv: list[str], *expected: str) -> str:
    """``argv`` exits 2 with one error line holding every ``expected`` text; that line."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    line = err.strip().splitlines()[-1]
    assert line.startswith("pywinch ") and ": error: " in line, err
    for text in expected:
        assert text in line, line
    return line


# --- logs -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def truncated_gz(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("gz") / "run.log.gz"
    path.write_bytes(gzip.compress(LOG.read_bytes())[:20_000])
    return path


@pytest.mark.parametrize("command", ["decode", "replay", "calibrate", "plot"])
def test_a_truncated_gz_log_is_one_line(
    capsys: pytest.CaptureFixture[str], truncated_gz: Path, tmp_path: Path, command: str
) -> None:
    extra = {"calibrate": ["-o", str(tmp_path / "c.toml")], "plot": ["-o", str(tmp_path / "p.png")]}
    _fails(
        capsys,
        [command, str(truncated_gz), *extra.get(command, [])],
        str(truncated_gz),
        "the compressed stream ends early (a truncated .gz file)",
    )
    assert not (tmp_path / "c.toml").exists() and not (tmp_path / "p.png").exists()


def test_a_gz_file_that_is_not_gzip(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "run.log.gz"
    path.write_bytes(LOG.read_bytes()[:3000])
    _fails(capsys, ["decode", str(path)], str(path), "not a readable gzip file")


def test_a_blf_with_a_short_header(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "short.blf"
    path.write_bytes((DATA / "python-can.blf").read_bytes()[:30])
    for command in ("decode", "replay"):
        _fails(capsys, [command, str(path)], str(path), "not a readable BLF file")


def test_random_bytes_are_not_a_log_but_a_log_with_bad_lines_decodes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    noise = tmp_path / "noise.bin"
    noise.write_bytes(bytes((k * 7919 + 13) % 256 for k in range(3000)))
    _fails(capsys, ["decode", str(noise)], str(noise), "not a CAN log: none of its")
    assert capsys.readouterr().out == ""  # no page of "malformed" lines before the error
    damaged = tmp_path / "damaged.log"
    damaged.write_text("garbage\n" + "".join(LOG.read_text().splitlines(True)[:50]) + "x\n")
    assert main(["decode", str(damaged)]) == 0
    err = capsys.readouterr().err
    assert "2 malformed lines" in err and "malformed at lines: 1, 52" in err


def test_timestamps_that_jump_backwards_are_reported_with_their_lines(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    lines = HEALTHY.read_text().splitlines(True)
    # Line 101's stamp goes back 1 s; line 5000 repeats its predecessor's stamp less 1 ms.
    t101 = float(lines[100][1:].split(")")[0])
    lines[100] = lines[100].replace(lines[100].split(")")[0][1:], f"{t101 - 1.0:.6f}", 1)
    t5000 = float(lines[4998][1:].split(")")[0])
    lines[4999] = lines[4999].replace(lines[4999].split(")")[0][1:], f"{t5000 - 0.001:.6f}", 1)
    path = tmp_path / "back.log"
    path.write_text("".join(lines))
    assert main(["decode", str(path)]) == 0
    err = capsys.readouterr().err
    assert "time goes backwards (2 frames earlier than the one before) at lines: 101, 5000" in err
    main(["replay", str(path)])
    out = capsys.readouterr().out
    assert "log: time goes backwards (2 frames earlier than the one before) at lines: 101" in out
    main(["replay", str(path), "--json"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["time_backwards"] == 2 and summary["time_backwards_lines"][:1] == [101]
    # The same through the full parser (a line it alone reads keeps the numpy reader out).
    path.write_text("".join(lines) + "(99.000000) vcan0 123#R\n")
    main(["replay", str(path)])
    assert "at lines: 101, 5000" in capsys.readouterr().out


def test_decode_json_is_valid_json_for_nan_and_infinity(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "nan.log"
    path.write_text(
        "(0.001000) vcan0 400#010000C07F000000\n"  # fi_value = NaN (float32)
        "(0.002000) vcan0 400#010000807F000000\n"  # fi_value = +inf
        "(0.003000) vcan0 400#01000080FF000000\n"  # fi_value = -inf
    )
    assert main(["decode", "--json", str(path)]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]  # strict
    values = [r["signals"]["fi_value"] for r in records if r["type"] == "frame"]
    assert values == ["NaN", "Infinity", "-Infinity"]


def test_json_records_name_non_finite_floats_anywhere() -> None:
    out = io.StringIO()
    print_json_record({"a": math.nan, "b": [1.0, -math.inf, {"c": math.inf}], "d": 2}, out)
    text = out.getvalue()
    assert json.loads(text) == {"a": "NaN", "b": [1.0, "-Infinity", {"c": "Infinity"}], "d": 2}
    assert ":NaN" not in text and "Infinity}" not in text  # no bare (invalid) NaN/Infinity


# --- the numpy reader and the line parser agree ----------------------------------------

_PIECES = st.sampled_from(
    ["(", ")", " ", "  ", "\t", "#", "##", ".", "R", "T", "r", "_", "\r", "\x1c", "\x85",
     "\xa0", "é", "\x00", "vcan0", "my can", "123", "7FF", "800", "12345678", "0", "00",
     "1", "1122", "0011223344556677", "001122334455667788", "1.000000", "0.5", "1e3",
     "inf", "nan", "\u0661", "-1.000000", "12345678901234.000001"]
)  # fmt: skip
_LINE = st.one_of(
    st.lists(_PIECES, max_size=8).map("".join),
    st.builds(
        "({}) {} {}#{}{}".format,
        st.sampled_from(["1.000000", "0.000001", "17.5", "1x.000000", "inf", "\u0661.000000"]),
        st.sampled_from(["vcan0", "can0", "a\x1cb", "a\x85b", "é", "", "a b", "x)"]),
        st.sampled_from(["123", "7FF", "800", "12345678", "1G3"]),
        st.sampled_from(["", "11", "1122334455667788", "1", "112233445566778899", "R"]),
        st.sampled_from(["", " R", " T", "  ", " X", "\r"]),
    ),
    st.text(max_size=40),
)


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(_LINE, min_size=1, max_size=6))
def test_the_array_reader_takes_only_lines_the_line_parser_takes_alike(
    tmp_path: Path, lines: list[str]
) -> None:
    """Whatever the lines, the numpy/regex reader either declines (None) or gives exactly
    the frames, in order, that the full parser reads from the same file, with no line of
    the file that the parser would call malformed."""
    path = tmp_path / "arbitrary.log"
    path.write_bytes(("\n".join(lines) + "\n").encode("utf-8", "surrogatepass"))
    fa = candump_arrays(path)
    if fa is None:
        return
    entries = list(read_log(path))
    assert all(e.message is not None for e in entries), entries
    parsed = [
        (e.timestamp, e.message.arbitration_id, bytes(e.message.data))
        for e in entries
        if e.message is not None
    ]
    kinds = [
        m.is_extended_id or m.is_remote_frame or m.is_error_frame or m.is_fd
        for e in entries
        if (m := e.message) is not None
    ]
    assert not any(kinds)
    got = [
        (float(fa.time[k]), int(fa.frame_id[k]), frame_bytes(fa, k)) for k in range(len(fa.time))
    ]
    assert got == parsed


# --- log writers: channel names, ASC and BLF times -------------------------------------


def test_simulate_refuses_a_channel_a_log_cannot_carry(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "x.log"
    for channel in ("my can", "", "can(0)", "a#b", "vcän0"):
        argv = ["simulate", "healthy", "-o", str(out), "--duration", "0.05", "--channel", channel]
        _fails(capsys, argv, f"channel {channel!r}: a candump -L line cannot carry it")
        assert not out.exists()
    argv = ["simulate", "healthy", "-o", str(out), "--duration", "0.05", "--channel", "can-test.1"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(["decode", str(out)]) == 0
    assert " 0 malformed lines" in capsys.readouterr().err


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log"])
@pytest.mark.parametrize("start", [0.0, 0.001, 0.0123, 1_797_512_725.001, 1_797_512_725.0995])
def test_asc_and_blf_read_back_at_the_times_written(
    tmp_path: Path, suffix: str, start: float
) -> None:
    """Plant time from 0 or 1 ms and wall-clock times whose milliseconds need padding."""
    path = tmp_path / f"run{suffix}"
    stamps = [start + k * 0.000731 for k in range(40)]
    writer = open_writer(path)
    for k, t in enumerate(stamps):
        writer.on_message_received(
            can.Message(
                timestamp=t,
                arbitration_id=0x100 + k % 3,
                data=bytes([k, 1, 2]),
                is_extended_id=False,
                channel="vcan0",
            )
        )
    writer.stop()
    back = [e.timestamp for e in read_log(path) if e.message is not None]
    assert len(back) == len(stamps) and None not in back
    assert all(b is not None for b in back)
    assert max(abs((b or 0.0) - t) for b, t in zip(back, stamps, strict=True)) < 2e-6


def test_an_asc_header_written_by_python_can_reads_its_milliseconds_right(
    tmp_path: Path,
) -> None:
    """python-can writes 1 ms as ``.1``; read as 100 ms that is 99 ms late."""
    import datetime

    path = tmp_path / "python-can.asc"
    path.write_text(
        "date Thu Dec 17 13:05:25.1 2026\nbase hex  timestamps absolute\n"
        "internal events logged\nBegin Triggerblock Thu Dec 17 13:05:25.1 2026\n"
        "   0.000000 Start of measurement\n"
        "   0.000500 1  100             Rx   d 1 01\n"
        "End TriggerBlock\n"
    )
    expected = datetime.datetime(2026, 12, 17, 13, 5, 25, 1000).timestamp() + 0.0005
    (entry,) = [e for e in read_log(path) if e.message is not None]
    assert entry.timestamp == pytest.approx(expected, abs=1e-6)


# --- options ---------------------------------------------------------------------------


def _numeric_options() -> list[tuple[str, str]]:
    """(command, option) of every numeric option of every command."""
    out = []
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, _ in _COMMANDS:
        for action in sub.choices[name]._actions:
            if action.option_strings and action.type is not None:
                out.append((name, action.option_strings[-1]))
    return out


def test_every_numeric_option_is_validated_by_one_type() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    plain = [
        (name, action.option_strings)
        for name, _ in _COMMANDS
        for action in sub.choices[name]._actions
        if action.type is not None and "number" not in getattr(action.type, "__qualname__", "")
    ]
    assert plain == []  # every one goes through cli._common.number
    assert len(_numeric_options()) >= 20


@pytest.mark.parametrize(("command", "option"), _numeric_options())
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999", "abc"])
def test_no_numeric_option_takes_nan_or_infinity(
    capsys: pytest.CaptureFixture[str], command: str, option: str, value: str
) -> None:
    line = _fails(capsys, [command, f"{option}={value}"], f"pywinch {command}: error: {option}")
    assert value in line


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate", "x.log", "-o", "c.toml", "--window", "4"], "--window must be >= 5, not 4"),
        (["calibrate", "x.log", "-o", "c.toml", "--window", "5.5"], "'5.5' is not an integer"),
        (["plot", "x.log", "--dpi", "0"], "--dpi must be > 0, not 0"),
        (["plot", "x.log", "--dpi", "1e6"], "--dpi must be <= 2400, not 1e6"),
        (["plant", "-c", "x", "--time-scale", "-1"], "--time-scale must be >= 0, not -1"),
        (["replay", "x.log", "--time-scale", "0"], "--time-scale must be > 0, not 0"),
    ],
)  # fmt: skip
def test_numeric_option_bounds(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    _fails(capsys, argv, message)


def test_calibrate_mtbfa_hours_inf(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "c.toml"
    argv = ["calibrate", str(HEALTHY), "-o", str(out), "--mtbfa-hours", "inf"]
    _fails(capsys, argv, "--mtbfa-hours: inf is not a finite number")
    assert not out.exists()


# --- scenario --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("faults = 5\n", ":1:"),
        ("seed = 18446744073709551616\n", ":1:"),
        ("seed = -1\n", "seed must be an integer in 0..2^64-1"),
        ("duration = nan\n", "duration"),
        ("duration = inf\n", "duration"),
    ],
)
def test_a_scenario_with_a_wrong_value_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "run.toml"
    path.write_text(text)
    out = tmp_path / "x.log"
    _fails(capsys, ["simulate", str(path), "-o", str(out)], str(path), message)
    assert not out.exists()


# --- config, calibration, design -------------------------------------------------------


_THRESHOLD = "threshold = 14.495760842170045"


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("window = 50", "window = 0", "window = 0 samples is outside 5..10000"),
        ("window = 50", "window = -5", "window = -5 samples is outside"),
        ("window = 50", "window = 1000000000", "is outside 5..10000"),
        ("window = 50", "window = 50.5", "window must be a whole number"),
        ("window = 50", 'window = "50"', "window must be a whole number"),
        (_THRESHOLD, "threshold = inf", "[residuals.r7] threshold = inf is not finite"),
        ("mean = ", "mean = nan #", "[residuals.r7] mean = nan is not finite"),
        ("delta = 1.0", 'delta = "1.0"', "[residuals.r7] delta must be a number"),
        ("mtbfa_hours = 8.0", "mtbfa_hours = inf", "mtbfa_hours = inf is not finite"),
        ("mtbfa_hours = 8.0", "mtbfa_hours = 0", "mtbfa_hours must be > 0"),
        ("deadband = ", "deadbnd = ", "[residuals.r7]: unknown key(s) deadbnd"),
        ("[residuals.r7]", "[residuals.r99]", "no entry for residual(s) r7"),
        ("sigma = ", "sigma = -", "sigma, delta, threshold must be > 0"),
    ],
)
def test_a_calibration_with_a_wrong_field_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, old: str, new: str, message: str
) -> None:
    path = tmp_path / "cal.toml"
    path.write_text(default_calibration_path().read_text().replace(old, new, 1))
    _fails(capsys, ["replay", str(LOG), "--calibration", str(path)], str(path), message)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("measurements = []\n", "measurements = [] leaves no residual to compute"),
        ('measurements = ["i_a", 5]\n', "measurements must be a list of names"),
        ('measurements = ["theta_d"]\n', "none of the design's residuals"),
        ("[model]\nR_s = nan\n", "[model]"),
        ("[model]\nR_s = inf\n", "[model]"),
    ],
)
def test_a_config_with_a_wrong_value_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "diag.toml"
    path.write_text(text)
    _fails(capsys, ["replay", str(LOG), "--config", str(path)], message)


def _design(tmp_path: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    design = json.loads(default_design_path().read_text())
    edit(design)
    path = tmp_path / "design.json"
    path.write_text(json.dumps(design))
    return path


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(design: dict[str, Any]) -> None:
        node: Any = design
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_set(("residuals",), []), "fault_signature_matrix is not residuals x faults"),
        (_set(("residuals", 0, "faults"), 5), "faults disagree with the FSM row"),
        (_set(("residuals", 0, "mso"), "e1"), "'mso' must be a list of names"),
        (_set(("residuals", 0, "name"), ["r7"]), "not a well-formed design (TypeError"),
        (_set(("faults", 0), "f1"), "not a well-formed design"),
        (_set(("fault_signature_matrix", 0), [1]), "fault_signature_matrix is not residuals x"),
        (_set(("isolability_matrix",), 7), "not a well-formed design"),
        (_set(("library",), None), "not a well-formed design"),
    ],
)  # fmt: skip
def test_a_design_with_a_malformed_entry_is_one_line(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    edit: Callable[[dict[str, Any]], None],
    message: str,
) -> None:
    path = _design(tmp_path, edit)
    _fails(capsys, ["replay", str(LOG), "--design", str(path)], str(path), message)


def test_a_design_without_residuals_never_decides_so_it_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    def empty(design: dict[str, Any]) -> None:
        design["residuals"] = []
        design["fault_signature_matrix"] = []
        n = len(design["faults"])
        design["isolability_matrix"] = [[1] * n for _ in range(n)]

    path = _design(tmp_path, empty)
    _fails(capsys, ["replay", str(LOG), "--design", str(path)], str(path),
           "the design has no residuals: the service would never decide")  # fmt: skip


# --- a DBC that loses a measurement ----------------------------------------------------


def test_a_dbc_that_renames_a_measurement_is_an_error_not_a_silent_suspension(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    dbc = tmp_path / "renamed.dbc"
    dbc.write_text(DBC.read_text().replace(" i_a ", " i_phase_a "))
    _fails(
        capsys,
        ["replay", str(LOG), "--dbc", str(dbc)],
        f"{dbc}: the DBC carries no signal i_a, which residual(s) r7, r12, r11 need",
    )
    _fails(capsys, ["diagnose", "--coverage", "--dbc", str(dbc)], "no signal i_a")
    out = tmp_path / "cal.toml"
    argv = ["calibrate", str(HEALTHY), "--dbc", str(dbc), "-o", str(out)]
    _fails(capsys, argv, f"{dbc}: the DBC carries no signal i_a, which residual(s) r7, r8")
    assert not out.exists()


def test_a_reduced_sensor_set_asked_for_is_printed(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    dbc = tmp_path / "renamed.dbc"
    dbc.write_text(DBC.read_text().replace(" i_a ", " i_phase_a "))
    config = tmp_path / "reduced.toml"
    from pywinch.diagnosis.residuals import GENERATORS

    have = sorted({m for g in GENERATORS.values() for m in g.measurements} - {"i_a"})
    config.write_text(f"measurements = {json.dumps(have)}\n")
    status = main(["replay", str(LOG), "--dbc", str(dbc), "--config", str(config)])
    assert status in (0, 1)
    err = capsys.readouterr().err
    assert "pywinch replay: not computed, for the reduced sensor set: r7 (no i_a)" in err
    assert "r11 (no i_a" in err and "r12 (no i_a" in err
    config.write_text('measurements = ["i_a", "i_b"]\n')
    argv = ["replay", str(LOG), "--dbc", str(dbc), "--config", str(config)]
    _fails(capsys, argv, "the config lists measurement(s) i_a that the DBC carries in no sensor")


# --- fuzz: arbitrary files of every kind ------------------------------------------------

_TOML_SCALAR = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
_TOML_KEYS = st.sampled_from(["a", "mean", "sigma", "r7", "i_a", "R_s"])


def _toml_nest(inner: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return st.one_of(st.lists(inner, max_size=3), st.dictionaries(_TOML_KEYS, inner, max_size=3))


_TOML_VALUE = st.recursive(_TOML_SCALAR, _toml_nest, max_leaves=6)


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"


def _toml_file(keys: list[str]) -> st.SearchStrategy[str]:
    return st.dictionaries(st.sampled_from(keys), _TOML_VALUE, max_size=4).map(
        lambda d: "".join(f"{k} = {_toml(v)}\n" for k, v in d.items())
    )


_CAL_KEYS = ["window", "mtbfa_hours", "residuals"]
_CONFIG_KEYS = ["model", "measurements", "signals", "counters"]
_SCENARIO_KEYS = ["name", "duration", "seed", "noise", "profile", "params", "faults"]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    status = main(argv)
    err = capsys.readouterr().err
    assert status in (0, 1, 2) and "Traceback" not in err, err
    if status == 2:
        assert err.strip().splitlines()[-1].startswith(f"pywinch {argv[0]}: error: "), err


_FUZZ = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@_FUZZ
@given(raw=st.binary(max_size=400), kind=st.sampled_from(["cal", "config", "design", "dbc"]))
def test_fuzz_arbitrary_bytes_as_any_session_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, raw: bytes, kind: str
) -> None:
    path = tmp_path / "file"
    path.write_bytes(raw)
    option = {"cal": "--calibration", "config": "--config", "design": "--design", "dbc": "--dbc"}
    _run(["diagnose", "--coverage", option[kind], str(path)], capsys)


@_FUZZ
@given(raw=st.binary(max_size=3000), suffix=st.sampled_from([".log", ".log.gz", ".asc", ".blf"]))
def test_fuzz_arbitrary_bytes_as_a_log(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, raw: bytes, suffix: str
) -> None:
    path = tmp_path / f"file{suffix}"
    path.write_bytes(raw)
    _run(["decode", str(path)], capsys)
    _run(["replay", str(path)], capsys)


@_FUZZ
@given(raw=st.binary(max_size=400), option=st.sampled_from(["scenario", "--params"]))
def test_fuzz_arbitrary_bytes_as_a_scenario_or_parameter_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, raw: bytes, option: str
) -> None:
    path = tmp_path / "file.toml"
    path.write_bytes(raw)
    out = tmp_path / "x.log"
    scenario = [str(path)] if option == "scenario" else ["healthy", "--params", str(path)]
    _run(["simulate", *scenario, "-o", str(out), "--duration", "0.01", "--force"], capsys)


@_FUZZ
@given(text=_toml_file(_CAL_KEYS), residual=_TOML_VALUE)
def test_fuzz_arbitrary_toml_values_in_a_calibration(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str, residual: Any
) -> None:
    base = default_calibration_path().read_text()
    path = tmp_path / "cal.toml"
    head, _, rest = base.partition("[residuals.r7]")
    path.write_text(
        text + "\n[residuals.r7]\nmean = " + _toml(residual) + rest
        if "residuals" not in text
        else text
    )
    _run(["diagnose", "--coverage", "--calibration", str(path)], capsys)
    path.write_text(
        head.replace("window = 50", "window = " + _toml(residual)) + "[residuals.r7]" + rest
    )
    _run(["diagnose", "--coverage", "--calibration", str(path)], capsys)


@_FUZZ
@given(text=_toml_file(_CONFIG_KEYS))
def test_fuzz_arbitrary_toml_values_in_a_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str
) -> None:
    path = tmp_path / "diag.toml"
    path.write_text(text)
    _run(["diagnose", "--coverage", "--config", str(path)], capsys)


@_FUZZ
@given(text=_toml_file(_SCENARIO_KEYS))
def test_fuzz_arbitrary_toml_values_in_a_scenario(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str
) -> None:
    path = tmp_path / "run.toml"
    path.write_text(text)
    out = tmp_path / "x.log"
    _run(["simulate", str(path), "-o", str(out), "--duration", "0.01", "--force"], capsys)


def _json_nest(inner: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    keys = st.text(max_size=4)
    return st.one_of(st.lists(inner, max_size=3), st.dictionaries(keys, inner, max_size=3))


_JSON_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
    _json_nest,
    max_leaves=5,
)
_DESIGN = json.loads(default_design_path().read_text())


def _paths(node: Any, prefix: tuple[Any, ...] = (), depth: int = 0) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if depth >= 3:
        return out
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k), depth + 1)
    elif isinstance(node, list):
        for i, v in enumerate(node[:2]):
            out += _paths(v, (*prefix, i), depth + 1)
    return out


_DESIGN_PATHS = _paths(_DESIGN)


@_FUZZ
@given(where=st.sampled_from(_DESIGN_PATHS), value=_JSON_VALUE)
def test_fuzz_arbitrary_json_values_in_a_design(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, where: tuple[Any, ...], value: Any
) -> None:
    design = copy.deepcopy(_DESIGN)
    _set(where, value)(design)
    path = tmp_path / "design.json"
    path.write_text(json.dumps(design))
    _run(["diagnose", "--coverage", "--design", str(path)], capsys)
