"""winch-plant's --allow-commands on a real vcan0 (inside tools/vcan-vm), with can-utils.

HIL_Command frames sent with cansend are acted on only with --allow-commands; without it they
are counted and ignored (the exit summary and the warning say so), and a set-point beyond the
plant's limits is refused with the flag. The plant runs time-scaled (the guest is slow); no
assertion depends on timing. The same node logic on the host: tests/test_command_gating.py.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from pywinch.dbc import default_dbc

from .test_winch_plant_vcan import Candump, _decode, _scenario, _winch_plant

pytestmark = pytest.mark.vcan

DB = default_dbc()
COMMAND = DB.get_message_by_name("HIL_Command")
STATUS_ID = DB.get_message_by_name("Drive_Status").frame_id


def _command_frame(counter: int, profile: int, speed: float, depth: float) -> str:
    data = COMMAND.encode(
        {"cmd_run": 1, "cmd_profile": profile, "cmd_counter": counter,
         "cmd_speed_setpoint": speed, "cmd_depth_setpoint": depth, "cmd_payload_mass": 0.0},
        strict=True,
    )  # fmt: skip
    return f"{COMMAND.frame_id:03X}#{data.hex().upper()}"


@pytest.mark.parametrize("allowed", [True, False])
def test_commands_sent_with_cansend(tmp_path: Path, allowed: bool) -> None:
    args = ["--scenario", str(_scenario(tmp_path)), "--time-scale", "0.2", "--duration", "4.0"]
    if allowed:
        args.append("--allow-commands")
    dump = tmp_path / "cmd.log"
    with Candump(dump) as cd:
        cmd = [_winch_plant(), "--channel", "vcan0", *args]
        plant = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # Wait for a few depth frames, then: a goto_depth above the upper end stop (refused
        # with the flag), and constant speed 0.4 m/s (lowering).
        deadline = time.monotonic() + 120
        while dump.read_text().count(" 130#") < 5 and time.monotonic() < deadline:
            time.sleep(0.2)
        subprocess.run(["cansend", "vcan0", _command_frame(1, 4, 0.4, 0.5)], check=True)
        subprocess.run(["cansend", "vcan0", _command_frame(2, 2, 0.4, 0.0)], check=True)
        out, err = plant.communicate(timeout=300)
    assert plant.returncode == 0, err
    frames = cd.frames()
    k = max(n for n, f in enumerate(frames) if f[1] == COMMAND.frame_id)
    after = [_decode(i, d) for _t, i, d in frames[k:] if i == STATUS_ID]
    assert len(after) >= 2
    if allowed:
        assert "commands allowed" in err
        assert after[-1]["drive_profile"] == 2
        assert after[-1]["drive_speed_setpoint"] == pytest.approx(0.4)
        assert "HIL_Command run goto_depth rejected: depth 0.50 m outside the end stops" in err
        assert "commands allowed: received 2, accepted 1, not allowed 0, out of range 0, " \
               "beyond the plant's limits 1" in out  # fmt: skip
    else:
        assert "commands off" in err
        assert {r["drive_profile"] for r in after} == {0}  # still holding
        assert "commands are not allowed (start the plant with --allow-commands" in err
        assert "ignored: 2 (commands not allowed 2)" in out
        assert "commands not allowed: received 2, accepted 0, not allowed 2" in out
