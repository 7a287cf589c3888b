"""The fault sensitivity table: the shipped file is valid and certified, the regressors are
the same in any block split, and the table predicts a fault's response on an operating run
that is not in its training grid (real plant, paired healthy/faulted runs, same seed)."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from pywinch.diagnosis.design import load_calibration
from pywinch.diagnosis.model import nominal_model
from pywinch.diagnosis.residuals import GENERATORS
from pywinch.diagnosis.sensitivity import (
    REGRESSORS,
    RegressorBank,
    SensitivityError,
    SensitivityTable,
    default_sensitivity_path,
    load_sensitivity,
    sensitivity_text,
    validate_table,
)
from tests.conftest import REPO


def _tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "make_sensitivity", REPO / "tools" / "make_sensitivity.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_sensitivity"] = mod  # the pool pickles its functions by module
    spec.loader.exec_module(mod)
    return mod


def test_shipped_table_is_valid_and_round_trips(tmp_path: Path) -> None:
    table = load_sensitivity()
    assert set(table.faults) == {f"f{k}" for k in range(1, 16)}
    assert table.window == load_calibration().window
    assert {table.faults[f].model for f in ("f5", "f14")} == {"feature"}
    assert {table.faults[f].model for f in ("f6", "f15")} == {"phase"}
    for fs in table.faults.values():
        for e in fs.entries:
            assert e.residual in GENERATORS and set(e.regressors) <= set(REGRESSORS)
            assert e.rel_error <= e.tolerance
    copy = tmp_path / "copy.toml"
    copy.write_text(sensitivity_text(table), encoding="utf-8")
    again = load_sensitivity(copy)
    assert dataclasses.replace(again, source="") == dataclasses.replace(table, source="")


def test_analytic_coefficients_are_recovered() -> None:
    """Where the linearisation gives the coefficient exactly, the plant's fit agrees."""
    table = load_sensitivity()
    m = nominal_model()

    def coef(f: str, r: str) -> tuple[float, ...]:
        return next(e.coef for e in table.faults[f].entries if e.residual == r)

    assert coef("f1", "r9")[0] == pytest.approx(-1.0, rel=0.02)  # −ΔR_s i_β
    assert coef("f3", "r7")[0] == pytest.approx(1.0, rel=0.02)  # the bias itself
    assert coef("f2", "r11")[0] == pytest.approx(m.r_wh / m.r_p, rel=0.02)
    assert coef("f8", "r30")[0] == pytest.approx(-1.0, rel=0.03)  # −θ C_k Δ


def test_a_table_beyond_its_tolerance_is_refused(tmp_path: Path) -> None:
    table = load_sensitivity()
    f1 = table.faults["f1"]
    bad_entry = dataclasses.replace(f1.entries[0], rel_error=f1.entries[0].tolerance * 2)
    bad = SensitivityTable(
        table.window,
        table.profiles,
        {**table.faults, "f1": dataclasses.replace(f1, entries=(bad_entry, *f1.entries[1:]))},
    )
    with pytest.raises(SensitivityError, match="exceeds its tolerance"):
        validate_table(bad)
    path = tmp_path / "bad.toml"
    path.write_text(sensitivity_text(bad).replace("pywinch-sensitivity", "other"), encoding="utf-8")
    with pytest.raises(SensitivityError, match="not a pywinch-sensitivity"):
        load_sensitivity(path)
    assert default_sensitivity_path().is_file()


def test_regressor_window_means_do_not_depend_on_the_block_split() -> None:
    rng = np.random.default_rng(3)
    n = 1000
    meas = {
        "theta_r": np.cumsum(rng.normal(0.05, 0.01, n)),
        "theta_d": np.cumsum(rng.normal(0.006, 0.001, n)),
        "i_a": rng.normal(0, 2, n),
        "i_b": rng.normal(0, 2, n),
        "i_c": rng.normal(0, 2, n),
        "z_pl": 10 + rng.normal(0, 1e-5, n),
        "x_inn": rng.normal(0, 0.1, n),
        "y_inn": -3 + rng.normal(0, 0.1, n),
        "x_inn2": rng.normal(0, 0.1, n),
        "y_inn2": -3 + rng.normal(0, 0.1, n),
    }
    pairs = load_sensitivity().pairs()
    m = nominal_model()
    whole = RegressorBank(pairs, 1e-3, 50).push(meas, m)
    split = RegressorBank(pairs, 1e-3, 50)
    parts = [
        split.push({k: v[a:b] for k, v in meas.items()}, m) for a, b in ((0, 137), (137, 1000))
    ]
    for p in pairs:
        np.testing.assert_allclose(np.concatenate([q[p] for q in parts]), whole[p], rtol=1e-12)


@pytest.mark.slow
def test_the_table_predicts_a_response_on_an_unseen_operating_run() -> None:
    """f3 at 30 mA and f10 at 12 LSB, on constant speed 0.35 m/s down with 27 kg (not in
    the training grid), seed 733: the window-mean response the table predicts from the
    measured regressors matches the paired plant difference within the certified error."""
    tool = _tool()
    table = load_sensitivity()
    cal = load_calibration()

    def job(fault: str | None, theta: float | None = None) -> object:
        profile = (("kind", "constant_speed"), ("speed", 0.35))
        return tool.Job("cs_0.35_27kg", profile, (("m_pl", 27.0),), fault, 733, theta)

    _, t, healthy, _ = tool.run_job(job(None))
    for fault, theta in (("f3", 0.03), ("f10", 12 * 5.992112452678286e-06)):
        _, _, faulted, reg = tool.run_job(job(fault, theta))
        sel = t > tool.ONSET + tool.SKIP
        for e in table.faults[fault].entries:
            actual = (faulted[e.residual] - healthy[e.residual])[sel]
            pred = theta * sum(
                c * reg[f"{e.residual}:{p}"][sel] for c, p in zip(e.coef, e.regressors, strict=True)
            )
            if np.sqrt(np.mean(actual**2)) < 0.5 * cal.residuals[e.residual].sigma:
                continue  # too small to judge here
            err = np.sqrt(np.mean((actual - pred) ** 2)) / np.sqrt(np.mean(actual**2))
            assert err < max(2 * e.rel_error, 0.05), (fault, e.residual, err)


def test_a_probe_bias_secant_is_the_exact_contact_force_change() -> None:
    """The secant regressors are (F(p) − F(p − g))/g of the healthy contact forces at the
    measured position; at hold with a ball at the bottom (a side ball at the edge of
    contact) the tangent is far from it, the secant is exact by construction."""
    from pywinch.diagnosis.residuals import _bearing_forces
    from pywinch.diagnosis.sensitivity import SECANT_GRID, regressor_signals, secant_name

    m = nominal_model()
    n = 3
    # the cage puts a ball at the bottom (270°): the balls at 0° and 180° barely touch
    meas = {
        "x_inn": np.array([0.0, 0.05, -0.05]),
        "y_inn": np.full(n, -8.0),
        "theta_r": np.zeros(n),
    }
    g = 0.2
    assert g in SECANT_GRID
    sig = regressor_signals(meas, m, ["k1_xx", secant_name("k1_xx", g), secant_name("k1_yx", g)])
    x, y = 1e-6 * meas["x_inn"], 1e-6 * meas["y_inn"]
    fx0, fy0 = _bearing_forces(x, y, meas["theta_r"], m)
    fx1, fy1 = _bearing_forces(x - 1e-6 * g, y, meas["theta_r"], m)
    assert fy0 is not None and fy1 is not None
    np.testing.assert_allclose(sig[secant_name("k1_xx", g)] * g, fx0 - fx1, rtol=1e-12)
    np.testing.assert_allclose(sig[secant_name("k1_yx", g)] * g, fy0 - fy1, rtol=1e-12)
    # the tangent at the measured position misses the response by far more than 20 %
    assert np.any(np.abs(sig["k1_xx"] * g / (fx0 - fx1) - 1.0) > 0.2)
