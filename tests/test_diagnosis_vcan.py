"""End to end on a real vcan0 (inside tools/vcan-vm): winch-plant -> diagnose -> GW_Alarm.

winch-plant runs time-scaled (the guest is slow), the fault is injected by a frame built
from the DBC and sent with can-utils' cansend, `pywinch diagnose` (with the same
--time-scale) listens on vcan0 and raises the alarm, and candump sees the GW_Alarm frame.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pywinch.dbc import default_dbc
from tests.test_winch_plant_vcan import Candump, _parse

pytestmark = [pytest.mark.vcan, pytest.mark.slow]

DB = default_dbc()
SCALE = 0.1


def _wait_for(path: Path, text: str, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return
        time.sleep(0.5)
    raise AssertionError(f"{text!r} did not appear in {path}: {path.read_text()[-2000:]}")


def test_fault_injected_by_frame_raises_the_alarm_seen_by_candump(
    vcan0: str, tmp_path: Path
) -> None:
    plant_bin = shutil.which("winch-plant")
    assert plant_bin is not None, "winch-plant is not on PATH"
    log = tmp_path / "bus.log"
    diag_out = tmp_path / "diag.jsonl"
    diag_err = tmp_path / "diag.err"
    with Candump(log, vcan0):
        plant = subprocess.Popen(
            [plant_bin, "--channel", vcan0, "--time-scale", str(SCALE), "--allow-fault-injection"],
            stdout=subprocess.DEVNULL,
            stderr=(tmp_path / "plant.err").open("wb"),
        )
        with diag_out.open("wb") as out, diag_err.open("wb") as err:
            diag = subprocess.Popen(
                [sys.executable, "-m", "pywinch", "diagnose", "-i", "socketcan", "-c", vcan0,
                 "--time-scale", str(SCALE), "--duration", "240", "--json"],
                stdout=out, stderr=err,
            )  # fmt: skip
        try:
            _wait_for(diag_err, "pywinch diagnose on socketcan", 180)
            time.sleep(15.0)  # 1.5 s of plant time: filters settled, healthy so far
            inject = DB.get_message_by_name("HIL_FaultInject")
            data = inject.encode(
                {"fi_fault": 3, "fi_mode": 1, "fi_shape": 0, "fi_value": 0.05,
                 "fi_onset_delay": 0.0, "fi_ramp_time": 0.0}
            )  # fmt: skip
            subprocess.run(
                ["cansend", vcan0, f"{inject.frame_id:03X}#{data.hex().upper()}"], check=True
            )
            try:
                _wait_for(diag_out, '"raised"', 120)
            except AssertionError as exc:  # say what the service and the plant said
                plant_err = (tmp_path / "plant.err").read_text()[-2000:]
                raise AssertionError(
                    f"{exc}\n--- diagnose stderr:\n{diag_err.read_text()[-3000:]}"
                    f"\n--- winch-plant stderr:\n{plant_err}"
                ) from None
            time.sleep(3.0)  # a few GW_Alarm repetitions
        finally:
            diag.send_signal(signal.SIGTERM)
            diag.wait(timeout=60)
            plant.send_signal(signal.SIGTERM)
            plant.wait(timeout=60)
    events = [json.loads(line) for line in diag_out.read_text().splitlines() if line.strip()]
    raised = [e for e in events if e.get("event") == "raised"]
    assert raised, diag_err.read_text()
    # alarm records only (the bus and summary records carry no event)
    assert all(e.get("event") not in ("raised", "updated") or "f3" in e["candidates"] or
               e["candidates"] == [] for e in events)  # fmt: skip
    assert "f3" in raised[0]["candidates"]
    alarm = DB.get_message_by_name("GW_Alarm")
    frames = [d for _, fid, d in _parse(log) if fid == alarm.frame_id]
    decoded = [alarm.decode(d, decode_choices=False) for d in frames]
    latched = [d for d in decoded if isinstance(d, dict) and d["alarm_latched"] == 1]
    assert latched, "candump saw no latched GW_Alarm"
    assert all(
        isinstance(d["alarm_candidates"], int) and d["alarm_candidates"] & 0b100 for d in latched
    )
