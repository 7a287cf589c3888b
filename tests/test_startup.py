"""Start-up: a command imports only what it needs (issue 15).

``pywinch --help``, ``decode`` and ``replay`` must start in a fraction of a second, so the
heavy libraries they do not need stay unimported: scipy.signal and scipy.stats (1.5-2 s of
imports, for the filter design and the χ² quantile of the ranking), matplotlib, and for
``--help`` numpy, cantools and python-can. Checked on the modules a fresh interpreter
holds after the command ran (a timing would depend on the machine's load; the benchmark
benchmarks/technician_speed.py measures the wall time).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pywinch.diagnosis.filter_table import FILTER_TABLE
from pywinch.diagnosis.filters import DerivativeFilter, design_with_scipy
from pywinch.diagnosis.residuals import GENERATORS
from tests.conftest import REPO

DATA = REPO / "tests" / "data"
GENERATOR = REPO / "tools" / "gen_filter_table.py"

_RUN = """
import contextlib, io, json, sys
from pywinch.cli.main import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        main(json.loads(sys.argv[1]))
    except SystemExit:
        pass
print(json.dumps(sorted(sys.modules)))
"""


def _modules_after(argv: list[str]) -> set[str]:
    done = subprocess.run(
        [sys.executable, "-c", _RUN, json.dumps(argv)],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    )
    return set(json.loads(done.stdout.splitlines()[-1]))


def _heavy(modules: set[str], roots: tuple[str, ...]) -> list[str]:
    return sorted(m for m in modules if m.split(".")[0] in roots or m in roots)


def test_help_imports_no_numpy_cantools_or_python_can() -> None:
    mods = _modules_after(["--help"])
    assert "pywinch.cli.main" in mods
    assert not _heavy(mods, ("numpy", "scipy", "cantools", "can", "matplotlib"))


@pytest.mark.parametrize("command", ["decode", "replay"])
def test_decode_and_replay_of_a_small_log_import_no_scipy_signal_stats_or_matplotlib(
    command: str, tmp_path: Path
) -> None:
    log = tmp_path / "small.log"
    log.write_text("".join(DATA.joinpath("plant-healthy.log").open().readlines()[:100]))
    mods = _modules_after([command, str(log)])
    assert f"pywinch.cli.{command}" in mods  # the command ran
    assert not _heavy(mods, ("scipy.signal", "scipy.stats", "matplotlib"))
    if command == "decode":  # a small log is decoded frame by frame: numpy is not needed
        assert not _heavy(mods, ("numpy", "scipy"))
    assert not [m for m in mods if m.startswith(("scipy.signal.", "scipy.stats."))
                and m != "scipy.signal._sigtools"]  # fmt: skip


def test_the_filter_table_is_scipys_design_bit_for_bit() -> None:
    # Every residual generator's τ at the drive's 1 ms is tabulated (none designed at start).
    assert {g.tau for g in GENERATORS.values()} == {tau for tau, _ in FILTER_TABLE}
    for (tau, dt), (nums, den, zis) in FILTER_TABLE.items():
        ref_nums, ref_den, ref_zis = design_with_scipy(tau, dt)
        filt = DerivativeFilter(tau, dt)
        assert np.array_equal(filt.denominator, ref_den) and np.array_equal(den, ref_den)
        for k in range(3):
            assert np.array_equal(filt.numerators[k], ref_nums[k])
            assert np.array_equal(np.array(nums[k]), ref_nums[k])
            assert np.array_equal(np.array(zis[k]), ref_zis[k])
            assert np.array_equal(filt.initial_state(k, 2.5), ref_zis[k] * 2.5)


def test_the_committed_filter_table_is_what_the_generator_writes() -> None:
    spec = importlib.util.spec_from_file_location("gen_filter_table", GENERATOR)
    assert spec is not None and spec.loader is not None
    gen_filter_table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen_filter_table)
    text = (REPO / "pywinch" / "diagnosis" / "filter_table.py").read_text(encoding="utf-8")
    assert text == gen_filter_table.render()


def test_a_filter_not_in_the_table_is_designed_by_scipy() -> None:
    filt = DerivativeFilter(0.0123, 0.002)
    ref_nums, ref_den, ref_zis = design_with_scipy(0.0123, 0.002)
    assert np.array_equal(filt.denominator, ref_den)
    assert all(np.array_equal(filt.numerators[k], ref_nums[k]) for k in range(3))
    assert np.array_equal(filt.initial_state(1, -3.0), ref_zis[1] * -3.0)


def test_the_filter_bank_is_lfilter_bit_for_bit() -> None:
    from scipy import signal

    from pywinch.diagnosis.filters import FilterBank

    rng = np.random.default_rng(3)
    u = np.cumsum(rng.normal(size=700))
    for tau in sorted({g.tau for g in GENERATORS.values()}):
        filt = DerivativeFilter(tau, 0.001)
        bank = FilterBank(filt)
        for order in range(3):
            b, a = filt.numerators[order], filt.denominator
            zi = signal.lfilter_zi(b, a) * u[0]
            first, zf = signal.lfilter(b, a, u[:300], zi=zi)
            second, _ = signal.lfilter(b, a, u[300:], zi=zf)
            got = np.concatenate([bank.apply("u", order, u[:300]), bank.apply("u", order, u[300:])])
            assert np.array_equal(got, np.concatenate([first, second]))
