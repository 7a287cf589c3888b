"""A technician who passes the wrong file (a binary, a directory, an empty log, the log where
the calibration goes) gets one line saying what is wrong with it and exit status 2, never a
traceback; the file is not touched."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pywinch.cli.main import main
from pywinch.textfile import TextFileError, load_json, load_toml

DATA = Path(__file__).parent / "data"
LOG = str(DATA / "plant-f3.log")


@pytest.fixture
def wrong(tmp_path: Path) -> dict[str, Path]:
    """A binary file, a text file that is no TOML/JSON/DBC, a directory, an empty file."""
    binary = tmp_path / "binary.bin"
    binary.write_bytes(bytes(range(256)) * 16)
    text = tmp_path / "notes.txt"
    text.write_text("winch serviced 2026-12-01 [ok\n")
    directory = tmp_path / "logs"
    directory.mkdir()
    empty = tmp_path / "empty.log"
    empty.write_bytes(b"")
    return {"binary": binary, "text": text, "directory": directory, "empty": empty}


def _fails_cleanly(capsys: pytest.CaptureFixture[str], argv: list[str], *expected: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("pywinch ") and "error:" in line, err
    for text in expected:
        assert text in line, line


@pytest.mark.parametrize(
    ("option", "kind", "message"),
    [
        (
            "--calibration",
            "binary",
            "not a text file (byte 128 is not UTF-8); is this the calibration file?",
        ),
        ("--calibration", "directory", "is a directory, not a calibration file"),
        ("--calibration", "text", "not valid TOML"),
        ("--config", "binary", "is this the config file?"),
        ("--config", "directory", "is a directory, not a config file"),
        ("--design", "binary", "is this the design file?"),
        ("--design", "text", "not valid JSON"),
        ("--dbc", "binary", "not a text file (it holds NUL bytes); is this the DBC?"),
        ("--dbc", "directory", "is a directory, not a DBC file"),
    ],
)
def test_a_wrong_file_for_an_option_is_named_with_what_is_wrong(
    capsys: pytest.CaptureFixture[str],
    wrong: dict[str, Path],
    option: str,
    kind: str,
    message: str,
) -> None:
    path = wrong[kind]
    before = sorted(p.name for p in path.parent.iterdir())
    _fails_cleanly(capsys, ["replay", LOG, option, str(path)], str(path), message)
    assert sorted(p.name for p in path.parent.iterdir()) == before  # nothing written


@pytest.mark.parametrize("command", ["replay", "plot", "calibrate", "decode"])
def test_a_directory_or_a_missing_file_given_as_the_log(
    capsys: pytest.CaptureFixture[str], wrong: dict[str, Path], tmp_path: Path, command: str
) -> None:
    extra = ["-o", str(tmp_path / "cal.toml")] if command == "calibrate" else []
    directory = str(wrong["directory"])
    # replay takes a directory as a fleet's logs (issue 15): one without files says so
    expected = (
        "a directory without log files" if command == "replay" else "is a directory, not a log file"
    )
    _fails_cleanly(capsys, [command, directory, *extra], expected)
    missing = str(tmp_path / "nope.log")
    _fails_cleanly(capsys, [command, missing, *extra], f"{missing}: no such file")


def test_calibrate_on_an_empty_log_says_so(
    capsys: pytest.CaptureFixture[str], wrong: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "cal.toml"
    _fails_cleanly(
        capsys,
        ["calibrate", str(wrong["empty"]), "-o", str(out)],
        f"{wrong['empty']}: no CAN data frames in this log",
    )
    assert not out.exists()


@pytest.mark.parametrize("command", ["simulate", "plant"])
def test_a_binary_scenario_or_parameter_file(
    capsys: pytest.CaptureFixture[str], wrong: dict[str, Path], tmp_path: Path, command: str
) -> None:
    binary = str(wrong["binary"])
    if command == "simulate":
        argv = ["simulate", binary, "-o", str(tmp_path / "x.log")]
        what = "scenario file"
    else:
        argv = ["plant", "-i", "virtual", "-c", "wrong-files", "--params", binary]
        what = "parameter file"
    _fails_cleanly(capsys, argv, binary, f"is this the {what}?")
    assert not (tmp_path / "x.log").exists()


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_any_bytes_load_or_fail_with_the_path_named(
    tmp_path_factory: pytest.TempPathFactory, raw: bytes
) -> None:
    """TOML and JSON readers: whatever the bytes, a result or a TextFileError naming the file."""
    path = tmp_path_factory.mktemp("bytes") / "file"
    path.write_bytes(raw)
    for load in (load_toml, load_json):
        try:
            load(path, "config file")
        except TextFileError as exc:
            assert str(exc).startswith(f"{path}: ")


@pytest.mark.parametrize("option", ["--params", "--scenario"])
def test_winch_plant_names_a_wrong_file_before_it_opens_the_bus(
    wrong: dict[str, Path], option: str
) -> None:
    """The C++ node checks its files first (the host has no SocketCAN: it never gets there)."""
    exe = str(Path(sys.executable).parent / "winch-plant")  # installed next to the venv's python
    for kind, message in [
        ("directory", "is a directory, not a TOML file"),
        ("binary", "not valid TOML"),
    ]:
        path = wrong[kind]
        proc = subprocess.run(
            [exe, "--channel", "vcan0", option, str(path)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 2, proc.stderr
        line = proc.stderr.strip()
        assert "\n" not in line and line.startswith(f"winch-plant: error: {path}"), line
        assert message in line
    missing = wrong["directory"] / "nope.toml"
    proc = subprocess.run(
        [exe, "--channel", "vcan0", option, str(missing)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"winch-plant: error: {missing}: no such file"
