"""``pywinch replay LOG... | DIR | GLOB``: a fleet's logs at once (issue 15), on the local
process pool and on a Dask ``LocalCluster``, with logs that cannot be replayed among them."""

from __future__ import annotations

import gzip
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from pywinch.cli.main import main
from pywinch.fleet import FleetOptions, expand_logs, fleet_summary, replay_fleet


def _simulate(scenario: str, out: Path, seconds: float) -> Path:
    cmd = [sys.executable, "-m", "pywinch", "simulate", scenario, "-o", str(out)]
    done = subprocess.run([*cmd, "--duration", str(seconds)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory of mixed logs: healthy, faulty, a truncated .gz, one that is no log."""
    where = tmp_path_factory.mktemp("fleet")
    logs = where / "logs"
    (logs / "winch2").mkdir(parents=True)
    _simulate("healthy", logs / "healthy.log", 8.0)
    bias = _simulate("current_sensor_bias", logs / "winch2" / "bias.log", 20.0)
    packed = gzip.compress(bias.read_bytes())
    (logs / "winch2" / "truncated.log.gz").write_bytes(packed[: len(packed) // 2])
    (logs / "notes.txt").write_text("winch 2 made a noise on Tuesday\n")
    (logs / ".hidden.log").write_text("left out\n")
    return logs


def _expected(fleet_dir: Path) -> dict[str, str]:
    return {
        str(fleet_dir / "healthy.log"): "healthy",
        str(fleet_dir / "notes.txt"): "error",
        str(fleet_dir / "winch2" / "bias.log"): "faulty",
        str(fleet_dir / "winch2" / "truncated.log.gz"): "error",
    }


def test_a_directory_expands_to_its_files_in_order(fleet_dir: Path) -> None:
    assert [str(p) for p in expand_logs([str(fleet_dir)])] == sorted(_expected(fleet_dir))
    assert expand_logs([str(fleet_dir / "**" / "*.log")]) == [
        fleet_dir / "healthy.log",
        fleet_dir / "winch2" / "bias.log",
    ]


def _check_rows(rows: list[Any], fleet_dir: Path) -> None:
    assert {r.log: r.status for r in rows} == _expected(fleet_dir)
    assert [r.log for r in rows] == sorted(_expected(fleet_dir))  # the order named
    by = {Path(r.log).name: r for r in rows}
    assert by["bias.log"].alarms >= 1 and "f3" in by["bias.log"].candidates
    assert by["healthy.log"].alarms == 0 and by["healthy.log"].frames > 10_000
    assert "truncated" in by["truncated.log.gz"].error
    assert "no winch sensor frames" in by["notes.txt"].error
    fleet = fleet_summary(rows)
    assert (fleet.logs, fleet.healthy, fleet.faulty, fleet.errors) == (4, 1, 1, 2)


def test_the_fleet_on_the_local_pool(fleet_dir: Path) -> None:
    rows = replay_fleet(expand_logs([str(fleet_dir)]), FleetOptions(), jobs=2)
    _check_rows(rows, fleet_dir)


def test_the_fleet_on_a_dask_local_cluster(fleet_dir: Path) -> None:
    import distributed

    local_cluster: Any = distributed.LocalCluster
    with local_cluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        rows = replay_fleet(
            expand_logs([str(fleet_dir)]), FleetOptions(), scheduler=cluster.scheduler_address
        )
    _check_rows(rows, fleet_dir)


def test_the_command_prints_a_row_per_log_and_the_fleet(
    fleet_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(["replay", str(fleet_dir), "--jobs", "2", "--progress"])
    assert status == 3  # an alarm (1) and logs that could not be replayed (2)
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0].split()[:3] == ["log", "status", "frames"]
    assert len(lines) == 1 + 4 + 2  # header, a row per log, the fleet and its faults
    assert "fleet: 4 logs: 1 healthy, 1 faulty, 2 not replayed" in captured.out
    assert "faulty logs by candidates:" in lines[-1] and "f3" in lines[-1]
    assert "4/4 logs" in captured.err and "100.0 %" in captured.err  # --progress
    healthy = main(["replay", str(fleet_dir / "healthy.log"), str(fleet_dir / "*.log")])
    assert healthy == 0  # named twice: replayed once
    assert len(capsys.readouterr().out.splitlines()) == 1 + 1 + 1


def test_the_command_json_is_a_record_per_log_and_the_fleet(
    fleet_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(["replay", str(fleet_dir / "**" / "*.log"), "--json"])
    assert status == 1
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["type"] for r in records] == ["log", "log", "fleet"]
    assert [r["status"] for r in records[:2]] == ["healthy", "faulty"]
    assert records[-1]["faulty"] == 1 and records[-1]["alarms"] == records[1]["alarms"]


def test_a_pattern_that_matches_nothing_is_one_clear_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(tmp_path / "*.log")]) == 2
    assert "no file matches" in capsys.readouterr().err
