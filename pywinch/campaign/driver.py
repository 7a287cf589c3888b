"""A whole campaign: the spec's cases through the executor, results on disk, the report.

``run_campaign`` expands the spec, runs the cases not done yet on the executor (a local
pool or a Dask cluster, :mod:`pywinch.executor`), appends each case's record to
``DIR/cases.jsonl`` as it completes (so an interrupted campaign resumes where it stopped,
with the same results: a case is a pure function of its spec entry), then computes the
metrics and writes the report (``DIR/result.json``, ``DIR/report.md``, PNGs). A case that
fails is recorded with its error and counted as failed in the report; the others finish.
``DIR/campaign.json`` says which spec and which build the results come from.
"""

from __future__ import annotations

import hashlib
import json
import random
import subprocess
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pywinch.campaign.metrics import compute_metrics
from pywinch.campaign.report import write_report
from pywinch.campaign.run import run_case
from pywinch.campaign.spec import CampaignSpec, Case, expand, load_spec
from pywinch.errors import UsageError
from pywinch.executor import build_info, make_executor

__all__ = ["CampaignRun", "Progress", "list_cases", "provenance", "run_campaign"]

#: ``progress(done, total, record)`` after each case (record: its result or failure).
Progress = Callable[[int, int, dict[str, Any]], None]

CASES_FILE = "cases.jsonl"
HEADER_FILE = "campaign.json"


@dataclass
class CampaignRun:
    """What a campaign produced: the records in case order, the metrics, the files."""

    spec: CampaignSpec
    records: list[dict[str, Any]]
    metrics: dict[str, Any]
    files: list[Path]
    ran: int  # cases run now (the others were found done in DIR)


def provenance() -> dict[str, Any]:
    """The build and the source commit the results are made with."""
    info = asdict(build_info())
    root = Path(__file__).resolve().parents[2]
    commit = dirty = None
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True, text=True, check=True, timeout=10,
        ).stdout.strip()  # fmt: skip
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, check=True, timeout=10,
        ).stdout  # fmt: skip
        dirty = bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        pass  # an installed package, not a checkout
    return info | {"commit": commit, "dirty": dirty}


def _spec_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _previous(out: Path, spec_hash: str) -> dict[str, Any]:
    """The header of the results already in ``out``; refused if of another spec."""
    header = out / HEADER_FILE
    if not header.exists():
        return {}
    try:
        previous: dict[str, Any] = json.loads(header.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {}
    if previous.get("spec_hash") != spec_hash:
        raise UsageError(
            f"{out} holds the results of another spec (or an edited one): "
            "give another -o DIR or delete it"
        )
    return previous


def _done(out: Path, ids: set[str], *, failed: bool = False) -> dict[str, dict[str, Any]]:
    """The records already in ``out`` for the cases ``ids`` (the successful ones only,
    unless ``failed``), by case id."""
    cases = out / CASES_FILE
    if not cases.exists():
        return {}
    done: dict[str, dict[str, Any]] = {}
    for line in cases.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by an interruption: that case runs again
        if (failed or rec.get("status") == "ok") and rec.get("id") in ids:
            done[rec["id"]] = rec
    return done


def _failed(case: Case, error: str) -> dict[str, Any]:
    return {
        "id": case.id,
        "status": "failed",
        "error": error,
        "healthy": case.healthy,
        "fault": case.fault,
        "fraction": case.fraction,
        "shape": case.shape,
        "profile": case.profile_name,
        "payload_kg": case.payload_kg,
        "depth_m": case.depth_m,
        "seed": case.seed,
        "duration": case.duration,
    }


def run_campaign(
    spec_path: str | Path,
    out_dir: str | Path,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    plots: bool = True,
    report_only: bool = False,
) -> CampaignRun:
    """Run (or resume) the campaign of ``spec_path`` into ``out_dir`` and write its report
    (``report_only``: the report of the cases found done in ``out_dir``, none run).

    The pending cases are handed out in an order shuffled by the campaign seed, so the
    cases done when a campaign is interrupted are a uniform sample of the grid and a
    partial report is not biased towards the first faults or profiles."""
    path = Path(spec_path)
    spec = load_spec(path)
    cases = expand(spec)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create: {exc.strerror}") from None
    spec_hash = _spec_hash(path)
    previous = _previous(out, spec_hash)
    ids = {c.id for c in cases}
    if report_only:  # nothing is run or rewritten: the report of what the runs left
        records = _done(out, ids, failed=True)
        header = previous or {"spec": str(path), "spec_hash": spec_hash, "name": spec.name}
        header["spec_cases"] = len(cases)
        ordered = [records[c.id] for c in cases if c.id in records]
        metrics = compute_metrics(ordered, spec)
        files = write_report(out, spec, ordered, metrics, header, plots=plots)
        return CampaignRun(spec, ordered, metrics, files, 0)
    done = _done(out, ids)
    now = provenance()
    header = {
        "spec": str(path),
        "spec_hash": spec_hash,
        "name": spec.name,
        "spec_cases": len(cases),
        "order": "shuffled",
    } | now
    if previous and done:  # resumed: the first run's provenance, and every later one's
        header = previous | {"spec_cases": len(cases)}
        if now["build_id"] != previous.get("build_id"):
            raise UsageError(
                f"{out} was made with _core build {previous.get('build_id')}, this is "
                f"{now['build_id']}: give another -o DIR to rerun on this build"
            )
        resumed = list(previous.get("resumed", []))
        header["resumed"] = [*resumed, {"commit": now["commit"], "dirty": now["dirty"]}]
    (out / HEADER_FILE).write_text(json.dumps(header, indent=2) + "\n", encoding="utf-8")
    pending = [c for c in cases if c.id not in done]
    random.Random(spec.seed).shuffle(pending)
    records = dict(done)
    # Only the good records are kept (a failed case runs again), then each new one is
    # appended as it completes.
    (out / CASES_FILE).write_text(
        "".join(json.dumps(r, sort_keys=True) + "\n" for r in done.values()), encoding="utf-8"
    )
    if pending:
        with make_executor(jobs, scheduler) as ex, (out / CASES_FILE).open("a") as sink:
            for outcome in ex.map_unordered(run_case, pending):
                case = pending[outcome.index]
                rec = outcome.value if outcome.ok and outcome.value else None
                record = rec if rec is not None else _failed(case, outcome.error)
                records[case.id] = record
                sink.write(json.dumps(record, sort_keys=True) + "\n")
                sink.flush()
                if progress is not None:
                    progress(len(records), len(cases), record)
    ordered = [records[c.id] for c in cases if c.id in records]
    metrics = compute_metrics(ordered, spec)
    files = write_report(out, spec, ordered, metrics, header, plots=plots)
    return CampaignRun(spec, ordered, metrics, files, len(pending))


def list_cases(spec_path: str | Path) -> list[Case]:
    """The cases of a spec (``pywinch campaign SPEC --list``)."""
    return expand(load_spec(spec_path))
