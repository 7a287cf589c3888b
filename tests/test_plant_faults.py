"""The 15 faults of thesis table 2.4: each changes what it should, and only after its onset."""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from pywinch.plant import FAULTS, MEASUREMENTS, Plant, PlantError, load_params

ONSET = 0.5  # s
LSB = {"v_a": 0.02, "v_b": 0.02, "v_c": 0.02, "i_a": 1e-3, "i_b": 1e-3, "i_c": 1e-3}
LSB |= {"theta_r": 2 * np.pi / 2**18, "theta_d": 2 * np.pi / 2**20, "z_pl": 1e-6}
LSB |= {"x_inn": 0.01, "y_inn": 0.01, "x_inn2": 0.01, "y_inn2": 0.01}
TICKS = 2500  # 2.5 s at 1 kHz
PROFILE = {"kind": "constant_speed", "speed": 0.3}

# fault: (mode, value, measurements that must change, measurements that must not change;
# None = not asserted).
CASES: dict[str, tuple[str, float, set[str], set[str] | None]] = {
    "f1": ("set", 15.6, {"v_a", "v_b", "v_c"}, None),
    "f2": ("set", 0.05, {"i_a", "i_b", "i_c", "v_a"}, None),
    "f3": ("offset", 0.05, {"i_a"}, set(MEASUREMENTS) - {"i_a"}),
    "f4": ("offset", 0.01, {"theta_r"}, set(MEASUREMENTS) - {"theta_r"}),
    "f5": ("set", 0.5, {"y_inn"}, set(MEASUREMENTS) - {"x_inn", "y_inn"}),
    "f6": ("set", 100.0, {"x_inn", "y_inn"}, set(MEASUREMENTS) - {"x_inn", "y_inn"}),
    "f7": ("offset", 1.0, {"x_inn"}, set(MEASUREMENTS) - {"x_inn"}),
    "f8": ("scale", 0.5, {"theta_r"}, None),
    "f9": ("set", 0.5, {"i_a", "i_b", "i_c"}, None),
    "f10": ("offset", 0.01, {"theta_d"}, set(MEASUREMENTS) - {"theta_d"}),
    "f11": ("scale", 0.9, {"z_pl"}, None),
    "f12": ("offset", 0.01, {"z_pl"}, set(MEASUREMENTS) - {"z_pl"}),
    "f13": ("offset", 1.0, {"y_inn2"}, set(MEASUREMENTS) - {"y_inn2"}),
    "f14": ("set", 0.5, {"y_inn2"}, set(MEASUREMENTS) - {"x_inn2", "y_inn2"}),
    "f15": ("set", 200.0, {"x_inn2", "y_inn2"}, set(MEASUREMENTS) - {"x_inn2", "y_inn2"}),
}


def run(fault: str | None, seed: int = 11) -> dict[str, npt.NDArray[np.float64]]:
    plant = Plant(seed=seed, profile=PROFILE)
    if fault is not None:
        mode, value, _, _ = CASES[fault]
        plant.inject(fault, mode, value, onset=ONSET)
    return plant.run(TICKS)


@cache
def healthy() -> dict[str, npt.NDArray[np.float64]]:
    return run(None)


def test_every_fault_of_table_2_4_is_covered() -> None:
    assert set(CASES) == set(FAULTS) == {f"f{k}" for k in range(1, 16)}


@pytest.mark.parametrize("fault", [f"f{k}" for k in range(1, 16)])
def test_fault_changes_its_outputs_only_after_onset(fault: str) -> None:
    ref, got = healthy(), run(fault)
    t = got["time"]
    before = t < ONSET - 1e-9
    col = {name: i for i, name in enumerate(MEASUREMENTS)}
    # Identical, bit for bit, before the onset (same seed, same noise).
    assert np.array_equal(got["measurements"][before], ref["measurements"][before])
    assert not got["faults"][before].any()
    assert (got["faults"][~before] == 1 << (int(fault[1:]) - 1)).all()
    _, _, changed, unchanged = CASES[fault]
    for name in changed:
        diff = np.abs(
            got["measurements"][~before, col[name]] - ref["measurements"][~before, col[name]]
        )
        assert diff.max() > 0, f"{fault} did not change {name}"
    # A sensor fault leaves the plant untouched: the other measurements are bit-identical.
    # A bearing fault leaves the rest of the plant untouched up to the integrator's error
    # (the shared CVODE takes other steps): one LSB for the smooth signals, and for the
    # other bearing's lightly damped ringing its global phase drift (docs/model.md).
    exact = FAULTS[fault].is_sensor
    for name in unchanged or ():
        diff = np.abs(got["measurements"][:, col[name]] - ref["measurements"][:, col[name]])
        limit = 0.0 if exact else LSB[name] * (10.0001 if "inn" in name else 1.0001)
        assert diff.max() <= limit, f"{fault} changed {name} by {diff.max()}"


def test_sensor_bias_ramp_grows_linearly_and_clears() -> None:
    plant = Plant(seed=5, profile={"kind": "hold"})
    ref = Plant(seed=5, profile={"kind": "hold"}).run(3000)["measurements"][:, 12]
    plant.inject("f12", "offset", 0.002, onset=1.0, shape="ramp", ramp_time=1.0)
    got = plant.run(2500)["measurements"][:, 12]
    t = np.arange(1, 2501) * 1e-3
    expected = 0.002 * np.clip(t - 1.0, 0.0, 1.0)
    assert np.abs((got - ref[:2500]) - expected).max() <= 1.01e-6  # one 1 µm LSB
    plant.clear("f12")
    after = plant.run(500)["measurements"][:, 12]
    assert np.array_equal(after, ref[2500:3000])


def test_parameter_step_restarts_the_integrator() -> None:
    plant = Plant(noise=False, profile=PROFILE)
    plant.step(100)
    before = plant.stats()["reinits"]
    plant.inject("f1", "set", 15.6)  # now
    plant.step(10)
    assert plant.stats()["reinits"] == before + 1
    assert plant.outputs()["R_s"] == 15.6


def test_fault_scale_offset_set_semantics_on_a_parameter() -> None:
    for mode, value, expected in (("scale", 2.0, 10.4), ("offset", 1.0, 6.2), ("set", 7.0, 7.0)):
        plant = Plant(noise=False)
        plant.inject("f1", mode, value, onset=0.0)
        plant.step(1)
        assert plant.outputs()["R_s"] == pytest.approx(expected)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fault": "f16", "mode": "set", "value": 1.0}, "unknown fault"),
        ({"fault": "f1", "mode": "double", "value": 1.0}, "mode must be"),
        ({"fault": "f1", "mode": "set", "value": -1.0}, "R_s must be >= 0"),
        ({"fault": "f1", "mode": "set", "value": float("nan")}, "must be finite"),
        ({"fault": "f3", "mode": "offset", "value": 0.1, "shape": "ramp"}, "ramp_time > 0"),
    ],
)
def test_bad_fault_requests_are_refused_clearly(kwargs: dict[str, Any], message: str) -> None:
    plant = Plant(noise=False)
    with pytest.raises(PlantError, match=message):
        plant.inject(**kwargs)


def test_bad_parameters_are_refused_clearly(tmp_path: Path) -> None:
    with pytest.raises(PlantError, match="unknown parameter 'r_s' \\(did you mean R_s\\?\\)"):
        Plant({"r_s": 1.0})
    with pytest.raises(PlantError, match="L_s must be > 0"):
        Plant({"L_s": 0.0})
    path = tmp_path / "p.toml"
    path.write_text('[params]\nm_pl = "heavy"\n')
    with pytest.raises(PlantError, match="m_pl must be a number"):
        load_params(path)
    path.write_text("[params]\nm_pl = 40.0\nR_s = 6.0\n")
    assert load_params(path) == {"m_pl": 40.0, "R_s": 6.0}
    with pytest.raises(PlantError, match="no such parameter file"):
        load_params(tmp_path / "missing.toml")
