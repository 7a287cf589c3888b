"""pywinch.executor: failing jobs are outcomes and the others finish; the build check."""

from __future__ import annotations

import re

import pytest

from pywinch import _core
from pywinch.executor import BuildInfo, ExecutorError, LocalExecutor, build_info, check_workers


def _inverse(x: int) -> float:
    return 1.0 / x


def test_a_failing_job_is_an_outcome_with_its_error_and_the_others_finish() -> None:
    with LocalExecutor(2) as ex:
        outcomes = sorted(ex.map_unordered(_inverse, [4, 0, 2, 0, 1]), key=lambda o: o.index)
    assert [o.index for o in outcomes] == [0, 1, 2, 3, 4]
    assert [o.ok for o in outcomes] == [True, False, True, False, True]
    assert [o.value for o in outcomes if o.ok] == [0.25, 0.5, 1.0]
    bad = outcomes[1].error
    assert bad == "ZeroDivisionError: float division by zero (at test_executor.py:14)"


def test_jobs_must_be_positive() -> None:
    with pytest.raises(ExecutorError, match="--jobs must be >= 1"):
        LocalExecutor(0)


def test_the_core_has_a_build_id_made_at_build_time() -> None:
    assert re.fullmatch(r"[0-9a-f]{16}", _core.build_id)
    info = build_info()
    assert info.build_id == _core.build_id and info.core_version == _core.__version__


def test_a_worker_of_another_build_is_refused_in_one_line_naming_it() -> None:
    here = build_info()
    other = BuildInfo(here.version, here.core_version, "0" * 16)
    check_workers(here, {"tcp://a:1": here, "tcp://b:2": here})
    with pytest.raises(ExecutorError) as err:
        check_workers(here, {"tcp://a:1": here, "tcp://b:2": other})
    text = str(err.value)
    assert "tcp://b:2" in text and "0" * 16 in text and here.build_id in text and "\n" not in text
    with pytest.raises(ExecutorError, match="cannot import pywinch: ModuleNotFoundError"):
        check_workers(here, {"tcp://c:3": "ModuleNotFoundError: No module named 'pywinch'"})
    with pytest.raises(ExecutorError, match="no workers"):
        check_workers(here, {})
