"""The diagnosis service survives its bus on a real vcan0 (inside tools/vcan-vm).

One run of ``pywinch diagnose`` beside a time-scaled ``winch-plant``, through, in turn:
the interface set down for 1 s and up again; ENOBUFS for 1 s (a ``pfifo limit 0`` root
qdisc drops every frame sent on vcan0, so every send fails with ENOBUFS, the service's and
the plant's); a flood of 3 s from ``cangen -g 0`` (an identifier the winch does not use) that
the guest's Python cannot keep up with, so the receive queue drops frames; the interface
deleted and created again (``winch-plant`` exits when its interface vanishes: a new one is
started). No traceback, no fault alarm through all of it, each trouble reported, GW_Status
degraded while frames are dropped, and the current-sensor bias (f3) injected 5 s after the
last recovery is raised.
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
from pywinch.diagnosis.decoder import decode_numbers
from tests.test_winch_plant_vcan import _parse

pytestmark = [pytest.mark.vcan, pytest.mark.slow]

DB = default_dbc()
SCALE = 0.05  # the guest is slow, and slower on a busy host
FLOOD_ID = 0x555  # not in the winch's contract


def _sh(*cmd: str) -> None:
    subprocess.run(cmd, check=True)


def _wait_for(path: Path, text: str, seconds: float, count: int = 1) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().count(text) >= count:
            return
        time.sleep(0.5)
    raise AssertionError(f"{text!r} x{count} did not appear in {path}: {path.read_text()[-3000:]}")


def _plant(vcan0: str, err: Path) -> subprocess.Popen[bytes]:
    plant_bin = shutil.which("winch-plant")
    assert plant_bin is not None, "winch-plant is not on PATH"
    return subprocess.Popen(
        [plant_bin, "--channel", vcan0, "--time-scale", str(SCALE), "--allow-fault-injection"],
        stdout=subprocess.DEVNULL,
        stderr=err.open("ab"),
    )


def test_diagnose_survives_down_up_enobufs_flood_and_a_deleted_interface(
    vcan0: str, tmp_path: Path
) -> None:
    out, err = tmp_path / "diag.jsonl", tmp_path / "diag.err"
    plant_err = tmp_path / "plant.err"
    plant = _plant(vcan0, plant_err)
    with out.open("wb") as o, err.open("wb") as e:
        diag = subprocess.Popen(
            [sys.executable, "-m", "pywinch", "diagnose", "-i", "socketcan", "-c", vcan0,
             "--time-scale", str(SCALE), "--duration", "3000", "--json"],
            stdout=o, stderr=e,
        )  # fmt: skip
    plants = [plant]
    flood_rate = 0.0
    try:
        _wait_for(err, "pywinch diagnose on socketcan", 900)
        time.sleep(20.0)  # 1 s of plant time: filters settled, healthy so far

        # 1. interface down for 1 s, then up
        _sh("ip", "link", "set", vcan0, "down")
        time.sleep(1.0)
        _sh("ip", "link", "set", vcan0, "up")
        _wait_for(err, "bus back after", 300)
        time.sleep(5.0)

        # 2. ENOBUFS for 1 s: a root qdisc that drops every frame sent
        _sh("tc", "qdisc", "add", "dev", vcan0, "root", "pfifo", "limit", "0")
        time.sleep(1.0)
        _sh("tc", "qdisc", "del", "dev", vcan0, "root")
        _wait_for(err, "transmit works again", 300)
        time.sleep(5.0)

        # 3. a flood the service cannot keep up with; GW_Status watched meanwhile
        status_log = tmp_path / "status.log"
        with status_log.open("wb") as fh:
            dump = subprocess.Popen(["candump", "-D", "-L", f"{vcan0},310:7FF"], stdout=fh)
        started = time.monotonic()
        flood = subprocess.run(
            ["timeout", "3", "cangen", vcan0, "-g", "0", "-I", f"{FLOOD_ID:X}", "-L", "8",
             "-D", "i", "-i", "-v"],
            stdout=subprocess.PIPE, check=False,
        )  # fmt: skip
        flood_rate = flood.stdout.count(b"\n") / (time.monotonic() - started)
        _wait_for(err, "receive queue overflowed", 300)
        time.sleep(3.0)
        dump.send_signal(signal.SIGINT)
        dump.wait(timeout=30)
        time.sleep(2.0)

        # 4. the interface deleted and created again; the plant exits with it: a new one
        _sh("ip", "link", "del", vcan0)
        plant.wait(timeout=60)
        time.sleep(1.0)
        _sh("ip", "link", "add", "dev", vcan0, "type", "vcan")
        _sh("ip", "link", "set", "up", vcan0)
        plant = _plant(vcan0, plant_err)
        plants.append(plant)
        _wait_for(err, "bus back after", 300, count=2)
        time.sleep(5.0)  # 5 s after the recovery
        inject = DB.get_message_by_name("HIL_FaultInject")
        data = inject.encode(
            {"fi_fault": 3, "fi_mode": 1, "fi_shape": 0, "fi_value": 0.05,
             "fi_onset_delay": 0.0, "fi_ramp_time": 0.0}
        )  # fmt: skip
        injected_at = time.time()
        _sh("cansend", vcan0, f"{inject.frame_id:03X}#{data.hex().upper()}")
        try:
            _wait_for(out, '"raised"', 600)
        except AssertionError as exc:
            raise AssertionError(
                f"{exc}\n--- diagnose stderr:\n{err.read_text()[-3000:]}"
                f"\n--- winch-plant stderr:\n{plant_err.read_text()[-2000:]}"
            ) from None
    finally:
        diag.send_signal(signal.SIGTERM)
        diag.wait(timeout=60)
        for p in plants:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                p.wait(timeout=60)
    text = err.read_text()
    print(text)  # the transitions, for the record
    print(f"flood: {flood_rate:,.0f} frames/s from cangen -g 0")
    assert "Traceback" not in text
    assert diag.returncode == 0, text
    records = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    alarms = [r for r in records if r["type"] == "alarm" and r["event"] in ("raised", "updated")]
    assert alarms, text
    assert alarms[0]["time"] >= injected_at, f"a false alarm before the injection: {alarms[0]}"
    assert "f3" in alarms[0]["candidates"]
    bus = [r["message"] for r in records if r["type"] == "bus"]
    assert any("bus lost: receive failed" in m and "ENETDOWN" in m for m in bus), bus
    assert any("transmit failed" in m and "ENOBUFS" in m for m in bus), bus
    assert any("receive queue overflowed" in m for m in bus), bus
    assert any("no such device" in m.lower() or "ENODEV" in m for m in bus), bus
    summary = next(r for r in records if r["type"] == "summary")
    print(summary)
    assert summary["bus_outages"] >= 2 and summary["bus_reopened"] >= 1
    assert summary["frames_not_sent"] > 0 and summary["frames_dropped"] > 0
    assert summary["bus_gaps"] >= 3
    status = DB.get_message_by_name("GW_Status")
    states = [decode_numbers(status, d)["gw_state"] for _, fid, d in _parse(status_log)
              if fid == status.frame_id]  # fmt: skip
    assert 2 in states, f"no degraded GW_Status during the flood: {states}"
