"""``pywinch decode``'s bulk path (pywinch.decoding_bulk) prints what the frame-by-frame
path prints, byte for byte, summary included, on every kind of line and block split."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pywinch.cli.main import main
from pywinch.dbc import default_dbc
from pywinch.decoding import FrameDecoder
from pywinch.decoding_bulk import BulkTextDecoder, TextBlock
from pywinch.logs.reader import read_log

DATA = Path(__file__).parent / "data"
DB = default_dbc()


def _frame_by_frame(path: Path, signals: list[str] | None = None) -> tuple[str, list[str]]:
    decoder = FrameDecoder(DB, signals)
    out = []
    for entry in read_log(path):
        rec = decoder.record(entry)
        if rec is not None:
            out.append(decoder.format_text(rec) + "\n")
    return "".join(out), decoder.summary.lines()


def _bulk(path: Path, block: int, signals: list[str] | None = None) -> tuple[str, list[str]]:
    decoder = FrameDecoder(DB, signals)
    out: list[str] = []
    blocks = 0
    for item in BulkTextDecoder(decoder, block).items(path):
        if isinstance(item, TextBlock):
            assert item  # a block is never empty
            blocks += 1
            out.append(item)
        else:
            out.append(decoder.format_text(item) + "\n")
    return "".join(out), decoder.summary.lines()


# Every kind of line pywinch decode meets, and values the bulk path must hand back.
_MIXED = [
    "(1700000000.000100) vcan0 100#E2040CFE12FD2A",  # Drive_Currents
    "(1700000000.000200) vcan0 101#9B00B2FFB3FF2A",
    "(1700000000.000300) vcan0 102#3F73A2012A",
    "(1700000000.000400) vcan0 300#2100F401E803D007",  # Drive_Status: VAL_ names
    "(1700000000.000500) vcan0 300#F100F401E803D007",  # drive_state 15: no VAL_ name
    "(1700000000.000600) vcan0 7F0#0039300000040000",  # HIL_PlantStats (multiplexed)
    "(1700000000.000700) vcan0 7F0#02500096002C0100",
    "(1700000000.000800) vcan0 7F0#0F500096002C0100",  # a multiplexer page not in the DBC
    "(1700000000.000900) vcan0 400#53CDCCCC3D194006",  # HIL_FaultInject: a float signal
    "(1700000000.001000) vcan0 123#1122",  # unknown identifier
    "(1700000000.001100) vcan0 100#E2040C",  # wrong length
    "(1700000000.001200) vcan0 100#R",  # remote request
    "(1700000000.001300) vcan0 20000004#0004000000000000",  # error frame (controller)
    "\tcontroller-problem{rx-error-warning}",  # candump -e explanation
    "(1700000000.001400) vcan0 12345678#11",  # extended identifier
    "(1700000000.001500) vcan0 100##1E2040CFE12FD2A",  # CAN FD
    "(1700000000.001600) vcan1 100#E2040CFE12FD2A",  # another interface
    "(1700000000.001700) vcan0 130#FFFFFF7F00",  # z_pl outside the DBC range
    "(1700000000.001800) vcan0 100#E2040CFE12FD2A T",  # direction column
    "(1700000000.0019) vcan0 100#E2040CFE12FD2A",  # 4 fraction digits
    "(1700000000.000050) vcan0 110#62A6FA0009",  # time goes backwards
    "this is not a frame",
    "",
    "   ",
    "(1700000000.002000) vcan0 100#E2040CFE12FD2A  ",  # trailing spaces
    "  vcan0  100   [7]  E2 04 0C FE 12 FD 2A",  # candump's default format
    "(1700000000.002100) vcan0 120#0000B51F",
    "(1700000000.002200) vcan0 121#0C80851F",
    "(1700000000.002300) vcan0 310#224003000A000100",
    "(1700000000.002400) vcan0 010#D10006FF122FD007",
    "(1700000000.002500) vcan0 020#9721001400140000",
    "(1700000000.002600) vcan0 021#040002",
    "(1700000000.002700) vcan0 100#",  # no data: wrong length
    "(17x0000000.002800) vcan0 100#E2040CFE12FD2A",
    "(1700000000.002900) vc)an0 100#E2040CFE12FD2A",
    "(1700000000.003000) vcan0 1#00",
]


def _write(path: Path, lines: list[str], newline: str = "\n", end: bool = True) -> Path:
    path.write_bytes((newline.join(lines) + (newline if end else "")).encode())
    return path


@pytest.mark.parametrize("block", [1 << 19, 4096, 64, 7, 1])
def test_every_kind_of_line_gives_the_same_text_and_summary(tmp_path: Path, block: int) -> None:
    log = _write(tmp_path / "mixed.log", _MIXED * 3)
    assert _bulk(log, block) == _frame_by_frame(log)
    signals = ["i_a", "drive_state", "stats_page", "z_pl"]
    assert _bulk(log, block, signals) == _frame_by_frame(log, signals)


@pytest.mark.parametrize(
    ("newline", "end"), [("\r\n", True), ("\r", True), ("\n", False), ("\r\n", False)]
)
def test_carriage_returns_and_a_missing_last_newline(
    tmp_path: Path, newline: str, end: bool
) -> None:
    log = _write(tmp_path / "crlf.log", _MIXED, newline, end)
    for block in (1 << 19, 50, 3):
        assert _bulk(log, block) == _frame_by_frame(log)


def test_bytes_that_are_not_utf8_read_as_the_text_reader_reads_them(tmp_path: Path) -> None:
    log = tmp_path / "bytes.log"
    log.write_bytes(b"(1700000000.000100) vcan0 100#E2040CFE12FD2A\n\xff\xfe\xc3 junk\n" * 5)
    for block in (1 << 19, 20, 1):
        assert _bulk(log, block) == _frame_by_frame(log)


@pytest.mark.parametrize(
    "name", ["candump-L.log", "candump-default.log", "candump-ta.log", "plant-f3.log"]
)
def test_the_real_logs_give_the_same_text_and_summary(name: str) -> None:
    log = DATA / name
    ref = _frame_by_frame(log)
    for block in (1 << 19, 5000):
        assert _bulk(log, block) == ref


def test_a_clean_log_is_printed_in_a_few_blocks(tmp_path: Path) -> None:
    log = DATA / "plant-healthy.log"
    decoder = FrameDecoder(DB)
    items = list(BulkTextDecoder(decoder).items(log))
    blocks = [i for i in items if isinstance(i, TextBlock)]
    # HIL_PlantStats (multiplexed) goes frame by frame; everything else in bulk
    assert all(not isinstance(i, TextBlock) and i["message"] == "HIL_PlantStats"
               for i in items if not isinstance(i, TextBlock))  # fmt: skip
    assert sum(b.count("\n") for b in blocks) > 0.95 * sum(1 for _ in log.open())


_LINE = st.one_of(
    st.sampled_from(_MIXED),
    st.builds(
        lambda i, d, t: f"({1700000000 + t:.6f}) vcan0 {i}#{d.hex().upper()}",
        st.sampled_from(
            [
                "100",
                "101",
                "102",
                "110",
                "120",
                "121",
                "130",
                "300",
                "310",
                "7F0",
                "010",
                "020",
                "021",
                "400",
                "555",
            ]
        ),
        st.binary(max_size=8),
        st.floats(0, 10, allow_nan=False),
    ),
    st.text(st.sampled_from("0123456789ABCDEF#R()._ -\tvcan"), max_size=40),
)


@settings(max_examples=150, deadline=None)
@given(lines=st.lists(_LINE, max_size=40), block=st.integers(1, 300))
def test_any_mix_of_lines_gives_the_same_text_and_summary(
    tmp_path_factory: pytest.TempPathFactory, lines: list[str], block: int
) -> None:
    log = _write(tmp_path_factory.mktemp("mix") / "mix.log", lines)
    assert _bulk(log, block) == _frame_by_frame(log)


def _cli(*argv: str, stdin: str | None = None) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    old = None
    if stdin is not None:
        import sys

        old, sys.stdin = sys.stdin, io.StringIO(stdin)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(list(argv))
    finally:
        if old is not None:
            import sys

            sys.stdin = old
    return status, out.getvalue(), err.getvalue()


def test_the_command_prints_the_same_as_from_standard_input(tmp_path: Path) -> None:
    # standard input takes the frame-by-frame path; malformed lines first are held and
    # printed before the first frame, as before.
    lines = ["garbage one", "garbage two", *(_MIXED * 250)]
    log = _write(tmp_path / "cli.log", lines)
    assert log.stat().st_size >= 1 << 18  # large enough for the bulk path
    from_file = _cli("decode", str(log))
    from_stdin = _cli("decode", "-", stdin=log.read_text())
    assert from_file == from_stdin
    assert from_file[0] == 0 and "UNKNOWN ID 123" in from_file[1]
    assert _cli("decode", str(log), "--signals", "i_a,gw_state") == _cli(
        "decode", "-", "--signals", "i_a,gw_state", stdin=log.read_text()
    )
