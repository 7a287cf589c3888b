"""``pywinch campaign``: spec validation, the cases on the real plant and diagnosis (local
pool and a real Dask LocalCluster give the same records), the metrics on hand-checkable
records, the report and its figures, a failing case among good ones."""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pywinch.campaign.driver import run_campaign
from pywinch.campaign.metrics import compute_metrics, mtbfa_bound, rate_bound
from pywinch.campaign.report import FIGURES
from pywinch.campaign.run import STANDSTILL_RAD, shaft_travel, true_size
from pywinch.campaign.spec import Case, SpecError, expand, load_spec, parse_spec
from pywinch.cli.main import main
from pywinch.diagnosis.model import nominal_model
from pywinch.hil import build_node, node_frame_arrays
from tests.conftest import REPO

# Three short cases: f1 at full and f3 at full on a hold, and one healthy run, 8 s each.
SIZE_TARGET = """
[targets]
size_full = { tolerance = 0.2, faults = ["f1", "f3"] }
"""

SMALL = """
[campaign]
name = "small"
seed = 7
duration = 8.0
settle = 3.0

[[profiles]]
name = "hold"
kind = "hold"

[conditions]
payload_kg = [20.0]
depth_m = [12.0]

[[faults]]
fault = "f1"
mode = "set"
nominal = 5.2
full = 15.6
unit = "ohm"

[[faults]]
fault = "f3"
mode = "offset"
full = 0.05
unit = "A"

[matrix]
fractions = [1.0]
onsets = [4.0]

[healthy]
hours = 0.00222222222
case_length = 8.0
"""

#: Fields that measure the machine, not the diagnosis.
TIMING = ("plant_s", "diagnosis_s")


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _without_timing(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in records]


# ---- spec validation ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (("fractions = [1.0]", 'fractions = [1.0, "x"]'), "matrix.fractions[1]"),
        (("fractions = [1.0]", "fractions = []"), "matrix.fractions"),
        (('fault = "f3"', 'fault = "f99"'), "faults[1].fault"),
        (('mode = "offset"', 'mode = "wobble"'), "faults[1].mode"),
        (('kind = "hold"', 'kind = "dance"'), "profiles[0].kind"),
        (("onsets = [4.0]", "onsets = [9.0]"), "matrix.onsets[0]"),
        (("onsets = [4.0]", "onsets = [1.0]"), "matrix.onsets[0]"),
        (("duration = 8.0", "duration = -1.0"), "campaign.duration"),
        (("case_length = 8.0", "case_length = 8.0\nwhatever = 1"), "healthy.whatever"),
        (("seed = 7", "seed = 7.5"), "campaign.seed"),
        (("hours = 0.00222222222", "hours = 1000.0"), "healthy.hours"),
        (("case_length = 8.0", "case_length = 0.5"), "healthy.case_length"),
        (('name = "small"', ""), "campaign.name"),
        (
            ("case_length = 8.0", "case_length = 8.0\n[targets]\nwrong_singel = 0"),
            "targets.wrong_singel",
        ),
        (
            ("case_length = 8.0", 'case_length = 8.0\n[targets]\nsize_full = { faults = ["f0"] }'),
            "targets.size_full.faults",
        ),
    ],
)
def test_a_wrong_spec_is_one_line_naming_the_key_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: tuple[str, str], key: str
) -> None:
    assert edit[0] in SMALL
    path = _write(tmp_path, SMALL.replace(edit[0], edit[1], 1))
    assert main(["campaign", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("pywinch campaign: error: ") and key in err, err
    assert "Traceback" not in err


def test_not_toml_and_missing_file_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = _write(tmp_path, "[campaign\nname=")
    for path in (bad, tmp_path / "missing.toml"):
        assert main(["campaign", str(path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(path) in err, err


_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 50),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.lists(st.one_of(st.floats(-1, 40), st.integers(-2, 40), st.text(max_size=3)), max_size=4),
)
_KEYS = [
    ("campaign", "duration"),
    ("campaign", "settle"),
    ("campaign", "seed"),
    ("matrix", "fractions"),
    ("matrix", "onsets"),
    ("matrix", "seeds"),
    ("matrix", "shapes"),
    ("conditions", "payload_kg"),
    ("healthy", "hours"),
    ("healthy", "case_length"),
]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(_KEYS), _VALUES)
def test_any_value_anywhere_is_accepted_or_a_one_line_error_naming_its_key(
    where: tuple[str, str], value: Any
) -> None:
    data = tomllib.loads(SMALL)
    table, key = where
    if value is None:
        data[table].pop(key, None)
    else:
        data[table][key] = value
    try:
        spec = parse_spec(data, "spec.toml")
    except SpecError as exc:
        text = str(exc)
        assert "\n" not in text and text.startswith("spec.toml: ")
        assert f"{table}." in text or "matrix" in text, text
        return
    cases = expand(spec)
    assert len({c.id for c in cases}) == len(cases)


def test_expansion_is_stable_and_seeds_depend_on_the_id_only(tmp_path: Path) -> None:
    spec = load_spec(_write(tmp_path, SMALL))
    cases = expand(spec)
    assert [c.id for c in cases] == [
        "f1-a1-step-hold-m20-z12-t4-s0",
        "f3-a1-step-hold-m20-z12-t4-s0",
        "healthy-0000-hold-m20-z12",
    ]
    more = load_spec(_write(tmp_path, SMALL.replace("[1.0]", "[1.0, 0.5]"), "more.toml"))
    seeds = {c.id: c.seed for c in expand(more)}
    assert all(seeds[c.id] == c.seed for c in cases)
    assert cases[0].value == pytest.approx(15.6) and cases[1].value == pytest.approx(0.05)


def test_the_shipped_specs_are_valid() -> None:
    acceptance = expand(load_spec(REPO / "campaigns" / "issue12.toml"))
    faults = {c.fault for c in acceptance if c.fault}
    assert len(faults) == 15
    assert {c.shape for c in acceptance if c.fault} == {"step", "ramp"}
    healthy = expand(load_spec(REPO / "campaigns" / "healthy-24h.toml"))
    hours = sum(c.duration for c in healthy) / 3600.0
    assert hours >= 24.0 and all(c.healthy for c in healthy)
    assert min(c.payload_kg for c in healthy) == 10.0 and max(c.payload_kg for c in healthy) == 40
    assert len({c.profile_name for c in healthy}) >= 5 and len({c.seed for c in healthy}) == len(
        healthy
    )


# ---- metrics on known inputs ---------------------------------------------------------------
def _rec(fault: str | None, answer: list[str] | None, delay: float | None = 0.1,
         fraction: float = 1.0, fa: int = 0, outcome: str = "") -> dict[str, Any]:  # fmt: skip
    detected = answer is not None
    iso = outcome or ("isolated" if answer and len(answer) == 1 else "fault_group")
    return {
        "id": f"{fault}-{fraction}-{answer}-{fa}",
        "status": "ok",
        "healthy": fault is None,
        "fault": fault,
        "fraction": fraction,
        "shape": "step",
        "profile": "hold",
        "onset": None if fault is None else 10.0,
        "duration": 3600.0 if fault is None else 30.0,
        "detected": detected,
        "delay": delay if detected else None,
        "final": (
            {"outcome": iso, "candidates": answer, "leading": None, "estimate": None}
            if detected
            else None
        ),
        "false_alarms": [{"time": 5.0, "residuals": ["r1"]}] * fa,
        "residuals": {},
    }


def test_metrics_on_hand_checkable_records(tmp_path: Path) -> None:
    spec = load_spec(_write(tmp_path, SMALL))
    records = [
        _rec("f1", ["f1"], 0.05),  # unique and correct
        _rec("f1", ["f1", "f2"], 0.15),  # a group with the truth
        _rec("f4", ["f8"], 0.3),  # a wrong single answer
        _rec("f4", None),  # missed
        _rec("f4", ["f4"], 0.2, fraction=0.1),  # a tenth, correct
        _rec(None, None),  # one healthy hour, quiet
        _rec(None, None, fa=1),  # one healthy hour, one false alarm
        {"id": "broken", "status": "failed", "error": "ValueError: no", "healthy": False},
    ]
    m = compute_metrics(records, spec)
    full = m["detection"]["full"]
    assert (full["cases"], full["detected"], full["faults_detected"]) == (4, 3, 1)
    assert full["faults_missed"] == ["f4"]
    assert full["delay"]["median"] == pytest.approx(0.15)
    iso = m["isolation"]
    assert iso["true_in_set"] == pytest.approx(3 / 4)
    assert iso["unique_correct"] == pytest.approx(2 / 4)
    assert iso["wrong_single"] == 1 and iso["mean_set_size"] == pytest.approx(5 / 4)
    rows = m["confusion"]["rows"]
    assert rows["f1"]["f1"] == 1 and rows["f1"]["group"] == 1
    assert rows["f4"]["f8"] == 1 and rows["f4"]["missed"] == 1 and rows["f4"]["f4"] == 1
    assert sum(sum(r.values()) for r in rows.values()) == 5
    assert m["in_set"]["rows"]["f1"] == {"f1": 2, "f4": 0}
    fa = m["false_alarms"]
    assert fa["in_healthy"] == 1 and fa["healthy_hours"] == pytest.approx(2.0)
    assert fa["pre_onset_hours"] == pytest.approx(5 * 10.0 / 3600.0)
    assert [f["id"] for f in m["failed"]] == ["broken"]
    assert m["per_profile"]["rows"]["f4"]["hold"] == {"cases": 3, "detected": 2}


def test_size_errors_and_their_target_on_hand_checkable_records(tmp_path: Path) -> None:
    spec = load_spec(_write(tmp_path, SMALL + SIZE_TARGET))
    records = [_rec("f1", ["f1"]), _rec("f1", ["f1"]), _rec("f3", ["f3"]), _rec("f3", ["f3"])]
    for r, err in zip(records, (0.05, -0.1, 0.15, -0.3), strict=True):
        r["size"] = {"truth": 1.0, "estimate": 1.0 + err, "two_sigma": 0.12, "error": err}
    m = compute_metrics(records, spec)
    size = m["detection"]["full"]["size"]
    assert size["f1"]["estimated"] == 2 and size["f1"]["within"] == 2
    assert size["f1"]["median_abs_error"] == pytest.approx(0.075)
    assert size["f1"]["covered_2sigma"] == 2
    assert size["f3"]["within"] == 1 and size["f3"]["max_abs_error"] == pytest.approx(0.3)
    (target,) = [t for t in m["targets"] if t["target"].startswith("size")]
    assert target["value"] == "1/2" and target["pass"] is False


def test_a_fault_not_visible_in_its_condition_is_counted_apart(tmp_path: Path) -> None:
    spec = load_spec(_write(tmp_path, SMALL))
    hidden = _rec("f2", None)
    hidden["not_visible"] = ["standstill"]
    records = [_rec("f1", ["f1"]), hidden, _rec("f2", ["f2"])]
    m = compute_metrics(records, spec)
    assert m["detection"]["full"]["cases"] == 2 and m["detection"]["full"]["faults_missed"] == []
    assert m["not_visible"]["cases"] == 1 and m["not_visible"]["detected"] == 0
    assert m["not_visible"]["per_fault"]["f2"]["conditions"] == ["standstill"]


@pytest.mark.parametrize(("kind", "turning"), [("hold", False), ("lower_hoist", True)])
def test_standstill_is_told_from_the_rotor_encoder(kind: str, turning: bool) -> None:
    case = Case("c", 1, 4.0, kind, {"kind": kind}, 20.0, 12.0)
    node = build_node(case.scenario())
    fa = node_frame_arrays(node, round(case.duration / node.tick_s), True)
    assert (shaft_travel(fa, 2.0) > STANDSTILL_RAD) is turning


@pytest.mark.parametrize(
    ("fault", "mode", "value", "truth"),
    [
        ("f1", "set", 15.6, 10.4),  # ΔR_s from the model's 5.2 Ω
        ("f3", "offset", -0.05, -0.05),  # a bias is signed
        ("f2", "scale", 10.0, 9.0 * 1e-3),  # Δb = 9 × the nominal b_friction
        ("f11", "scale", 0.9, 0.1),  # A_w −10 %: a loss of 0.1
        ("f6", "set", 100.0, 100.0),  # no nominal: the force itself
    ],
)
def test_the_true_size_is_in_the_estimates_unit(
    fault: str, mode: str, value: float, truth: float
) -> None:
    model = nominal_model({})
    case = Case("c", 0, 10.0, "hold", {"kind": "hold"}, 20.0, 12.0, fault, mode, value)
    if fault == "f2":
        truth = 9.0 * model.b_friction
    assert true_size(case, model) == pytest.approx(truth)


def test_zero_false_alarms_in_24_h_bound_mtbfa_at_8_h() -> None:
    assert mtbfa_bound(0, 24.0, 0.05) == pytest.approx(24.0 / -math.log(0.05))
    assert mtbfa_bound(0, 24.0, 0.05) == pytest.approx(8.01, abs=0.01)
    assert rate_bound(0, 24.0, 0.01) == pytest.approx(-math.log(0.01) / 24.0)
    # One alarm: χ²(0.95, 4)/2 = 4.744 alarms' worth; 38 h are needed to still show 8 h.
    assert rate_bound(1, 38.0, 0.05) == pytest.approx(4.7439 / 38.0, rel=1e-3)


# ---- real runs ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    tmp = tmp_path_factory.mktemp("campaign")
    spec = _write(tmp, SMALL)
    out = tmp / "local"
    assert main(["campaign", str(spec), "-o", str(out), "--jobs", "2"]) == 0
    records = [json.loads(line) for line in (out / "cases.jsonl").read_text().splitlines()]
    return out, records


def test_a_small_campaign_detects_and_isolates_on_the_real_plant(
    local_run: tuple[Path, list[dict[str, Any]]],
) -> None:
    _, records = local_run
    by_id = {r["id"]: r for r in records}
    assert len(by_id) == 3 and all(r["status"] == "ok" for r in records)
    f1 = by_id["f1-a1-step-hold-m20-z12-t4-s0"]
    assert f1["detected"] and 0 < f1["delay"] < 2.0 and "f1" in f1["final"]["candidates"]
    # The final estimate is recorded, and scored against the injected ΔR_s = 10.4 Ω.
    assert f1["final"]["leading"] == "f1" and f1["final"]["estimate"]["unit"] == "Ω"
    assert f1["size"]["truth"] == pytest.approx(10.4)
    assert abs(f1["size"]["error"]) < 0.2
    assert f1["frames"] > 0 and f1["frames_lost"] == 0 and f1["fast_path"]
    healthy = by_id["healthy-0000-hold-m20-z12"]
    assert healthy["false_alarms"] == [] and not healthy["detected"]
    assert all(v["max_cusum_ratio"] < 1.0 for v in healthy["residuals"].values())


def test_the_report_files_exist_and_hold_the_figures(
    local_run: tuple[Path, list[dict[str, Any]]],
) -> None:
    out, _ = local_run
    result = json.loads((out / "result.json").read_text())
    assert result["campaign"]["build_id"] and len(result["cases"]) == 3
    assert result["metrics"]["detection"]["full"]["cases"] == 2
    report = (out / "report.md").read_text()
    for name in FIGURES:
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert f"]({name})" in report
    assert "MTBFA" in report and "false alarms" in report


def test_resuming_a_finished_campaign_runs_nothing_and_gives_the_same_records(
    local_run: tuple[Path, list[dict[str, Any]]], capsys: pytest.CaptureFixture[str]
) -> None:
    out, records = local_run
    spec = out.parent / "spec.toml"
    capsys.readouterr()
    assert main(["campaign", str(spec), "-o", str(out), "--no-plots"]) == 0
    assert "(0 run now)" in capsys.readouterr().out
    again = [json.loads(line) for line in (out / "cases.jsonl").read_text().splitlines()]
    assert sorted(again, key=lambda r: r["id"]) == sorted(records, key=lambda r: r["id"])


def test_an_interrupted_campaign_reports_what_it_has_and_says_it_is_partial(
    local_run: tuple[Path, list[dict[str, Any]]], tmp_path: Path
) -> None:
    out, _ = local_run
    part = tmp_path / "part"
    shutil.copytree(out, part)
    lines = (part / "cases.jsonl").read_text().splitlines()
    (part / "cases.jsonl").write_text("\n".join(lines[:2]) + "\n")
    header = json.loads((part / "campaign.json").read_text())
    spec = out.parent / "spec.toml"
    assert main(["campaign", str(spec), "-o", str(part), "--report-only", "--no-plots"]) == 0
    assert len((part / "cases.jsonl").read_text().splitlines()) == 2  # nothing run
    assert json.loads((part / "campaign.json").read_text()) == header  # the run's provenance
    report = (part / "report.md").read_text()
    assert "**Partial: 2 of the spec's 3 cases**" in report
    assert header["commit"] is None or header["commit"] in report


def test_a_dask_local_cluster_gives_the_same_records(
    local_run: tuple[Path, list[dict[str, Any]]], tmp_path: Path
) -> None:
    import distributed

    local_cluster: Any = distributed.LocalCluster

    _, records = local_run
    spec = local_run[0].parent / "spec.toml"
    with local_cluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        result = run_campaign(spec, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert result.ran == 3
    key = lambda r: r["id"]  # noqa: E731
    assert _without_timing(sorted(result.records, key=key)) == _without_timing(
        sorted(records, key=key)
    )


def test_a_failing_case_is_reported_and_the_others_finish(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A depth shallower than the wire's own length is impossible: the core refuses it.
    text = SMALL.replace("depth_m = [12.0]", "depth_m = [12.0, 0.01]")
    text = text.replace('fault = "f3"', 'fault = "f4"').replace("full = 0.05", "full = 5e-4")
    spec = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "-o", str(out), "--jobs", "2", "--json"]) == 1
    captured = capsys.readouterr()
    lines = [json.loads(line) for line in captured.out.splitlines()]
    cases = {r["id"]: r for r in lines if r["type"] == "case"}
    assert len(cases) == 5
    failed = {i for i, r in cases.items() if r["status"] == "failed"}
    assert failed == {i for i in cases if "-z0.01" in i}
    assert all("z_init" in cases[i]["error"] for i in failed)
    assert all(cases[i]["status"] == "ok" for i in set(cases) - failed)
    metrics = lines[-1]
    assert metrics["type"] == "metrics" and len(metrics["failed"]) == 2
    assert "failed" in captured.err
