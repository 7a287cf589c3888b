"""HIL_Command is gated like fault injection: the C++ node (cpp/sim/hil_node.cpp, shared by
``winch-plant`` and ``pywinch plant``) acts on it only when commands are allowed, counts and
ignores it otherwise, and refuses set-points outside the DBC's ranges or beyond the plant's
limits (counted). The node directly, and hosted by ``pywinch plant``'s host on python-can's
virtual bus (winch-plant's flag: tests/test_winch_plant_commands_vcan.py, in the VM).
"""

from __future__ import annotations

import math
from typing import Any

import can
import pytest

from pywinch import _core
from pywinch.cli.main import main
from pywinch.dbc import default_dbc
from pywinch.hil import build_node
from pywinch.plant import Scenario

from .test_plant_bus import _BusRun, _decode, _decode_all, _run_ticks, _status

DB = default_dbc()
COMMAND = DB.get_message_by_name("HIL_Command")
STATUS_ID = DB.get_message_by_name("Drive_Status").frame_id
STATS_ID = DB.get_message_by_name("HIL_PlantStats").frame_id


def _command(counter: int, *, run: float = 1, profile: float = 2, speed: float = 0.0,
             depth: float = 0.0, mass: float = 0.0) -> bytes:  # fmt: skip
    return COMMAND.encode(
        {"cmd_run": int(run), "cmd_profile": int(profile), "cmd_counter": counter,
         "cmd_speed_setpoint": speed, "cmd_depth_setpoint": depth, "cmd_payload_mass": mass},
        strict=True,
    )  # fmt: skip


def _node(allow_commands: bool) -> _core.PlantNode:
    return _core.PlantNode({}, 0, False, {"kind": "hold"}, [], allow_commands=allow_commands)


def test_commands_are_ignored_and_counted_unless_allowed() -> None:
    node = _node(False)
    _run_ticks(node, 200)
    node.take_events()
    run = _command(1, speed=0.5)
    assert node.handle_frame(COMMAND.frame_id, False, run) == "commands not allowed"
    assert node.handle_frame(COMMAND.frame_id, False, _command(2, run=0)) == "commands not allowed"
    status = _status(_run_ticks(node, 2000))
    assert {int(s["drive_profile"]) for s in status} == {0}  # still holding
    assert {s["drive_speed_setpoint"] for s in status} == {0.0}
    stats = node.stats()
    assert stats["commands"] == {"received": 2, "accepted": 0, "not_allowed": 2,
                                 "out_of_range": 0, "rejected": 0, "duplicate": 0}  # fmt: skip
    assert stats["rx_by_result"]["commands not allowed"] == 2 and stats["rx_ignored"] == 2
    warnings = [text for _t, warning, text in node.take_events() if warning]
    assert len(warnings) == 1 and "--allow-commands" in warnings[0]  # once, then counted
    assert "commands not allowed: received 2, accepted 0, not allowed 2" in node.summary()


def test_the_plant_limits_follow_from_its_parameters() -> None:
    limits = _node(True).command_limits
    # Back-EMF at the drive's voltage limit (no load), from the parameters of appendix A.1.
    u_max = 400.0 * math.sqrt(2.0) / math.sqrt(3.0) * 1.5
    psi_r = 2.5 / (math.sqrt(2.0) * 2.0)
    n = 127.0 / 19.0
    assert limits["max_speed"] == pytest.approx(u_max / (2.0 * psi_r) * 0.0508 / n)
    assert limits["max_payload_mass"] == pytest.approx(3.0 * 2.5 * 2.07 * n / (0.0508 * 9.81))
    assert (limits["min_depth"], limits["max_depth"]) == (1.5, 2000.0)
    short = _core.PlantNode({}, 0, False, {"kind": "hold", "max_depth": 50.0}, [], True, False,
                            True)  # fmt: skip
    assert short.command_limits["max_depth"] == 50.0  # the wire paid out at the lower end stop


@pytest.mark.parametrize(
    ("signals", "result"),
    [
        ({"profile": 4, "depth": 1.0, "speed": 0.5}, "rejected by the plant"),  # above the top
        ({"profile": 4, "depth": 60.0, "speed": 0.5}, "rejected by the plant"),  # beyond 50 m
        ({"profile": 4, "depth": 12.0, "speed": 4.0}, "rejected by the plant"),  # too fast
        ({"profile": 2, "speed": -4.5}, "rejected by the plant"),
        ({"profile": 5, "mass": 400.0}, "rejected by the plant"),  # more than the drive holds
        ({"profile": 4, "depth": 12.0, "speed": 0.5}, "accepted"),
        ({"profile": 2, "speed": -0.3}, "accepted"),
        ({"profile": 5, "mass": 40.0}, "accepted"),
    ],
)
def test_set_points_beyond_the_plants_limits_are_refused(
    signals: dict[str, float], result: str
) -> None:
    node = _core.PlantNode({}, 0, False, {"kind": "hold", "max_depth": 50.0}, [], True, False,
                           True)  # fmt: skip
    _run_ticks(node, 100)
    node.take_events()
    assert node.handle_frame(COMMAND.frame_id, False, _command(1, **signals)) == result
    before = _status(_run_ticks(node, 200))[-1]
    cmd = node.stats()["commands"]
    if result == "accepted":
        assert cmd["accepted"] == 1 and before["drive_profile"] == signals["profile"]
    else:
        assert cmd["rejected"] == 1 and before["drive_profile"] == 0  # still holding
        assert any("rejected" in text for _t, w, text in node.take_events() if w)
        assert node.stats()["rx_ignored"] == 1


def test_out_of_range_commands_are_counted_even_when_not_allowed() -> None:
    for allowed in (True, False):
        node = _node(allowed)
        bad_profile = bytes([1 | (7 << 2), 0, 0, 0, 0, 0, 0, 0])  # cmd_profile 7 is outside 0..5
        assert node.handle_frame(COMMAND.frame_id, False, bad_profile) == "out of range"
        assert node.stats()["commands"]["out_of_range"] == 1


@pytest.mark.parametrize("allowed", [True, False])
def test_commands_over_the_virtual_bus(allowed: bool) -> None:
    sc = Scenario(name="hold", profile={"kind": "hold"}, noise=False)
    node = build_node(sc, allow_commands=allowed)
    with _BusRun(node, f"plant-cmd-{allowed}", duration=2.5) as run:
        run.recv_until(lambda m: m.arbitration_id == STATUS_ID)
        n_before = len(run.received)
        run.send(COMMAND.frame_id, _command(1, speed=0.4))
        run.send(COMMAND.frame_id, _command(2, profile=4, depth=0.5, speed=0.4))  # above the top
        run.send(COMMAND.frame_id, _command(2, profile=4, depth=0.5, speed=0.4))  # a duplicate
        # Until a statistics frame of page 6 (the commands) after the command took effect.
        seen: list[int] = []

        def page6(m: can.Message) -> bool:
            if m.arbitration_id == STATS_ID and _decode(STATS_ID, bytes(m.data))["stats_page"] == 6:
                seen.append(len(run.received))
                return len(seen) >= 2
            return False

        run.recv_until(page6)
    assert run.status == 0
    after = _decode_all(f for f in run.frames()[n_before:] if f[0] == STATUS_ID)["Drive_Status"]
    stats: dict[str, Any] = node.stats()
    stats_pages = _decode_all(run.frames()).get("HIL_PlantStats", [])
    page = [r for r in stats_pages if r["stats_page"] == 6][-1]
    if allowed:
        assert after[-1]["drive_profile"] == 2
        assert after[-1]["drive_speed_setpoint"] == pytest.approx(0.4)
        assert stats["commands"]["accepted"] == 1 and stats["commands"]["rejected"] == 1
        assert stats["commands"]["duplicate"] == 1
        assert (page["stats_cmd_accepted"], page["stats_cmd_refused"]) == (1, 1)
    else:
        assert {r["drive_profile"] for r in after} == {0}
        assert stats["commands"]["not_allowed"] == 3
        assert (page["stats_cmd_not_allowed"], page["stats_cmd_accepted"]) == (3, 0)
    assert "--allow-commands" in run.log.getvalue() or allowed


def test_pywinch_plant_has_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    for flag in ([], ["--allow-commands"]):
        args = ["plant", "-i", "virtual", "-c", "cli-commands", "--time-scale", "0",
                "--duration", "0.2", "--scenario", "healthy", *flag]  # fmt: skip
        assert main(args) == 0
        out, err = capsys.readouterr()
        state = "allowed" if flag else "off"
        assert f"commands {state}" in err
        assert f"commands {'allowed' if flag else 'not allowed'}: received 0" in out
