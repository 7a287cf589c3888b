"""``pywinch plot``: the figure's content (lamps, markers, bands, thresholds), not only a file."""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg
from matplotlib.axes import Axes
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from pywinch.cli.main import main
from pywinch.diagnosis.replay import ReplayResult, frames_from_log, replay_log
from pywinch.plots import COLORS, PlotData, collect, decode_signals, draw, time_origin


def _simulate(path: Path, scenario: str, seconds: float) -> Path:
    assert main(["simulate", scenario, "-o", str(path), "--duration", str(seconds)]) == 0
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("plot-logs")
    return {
        "rs_increase": _simulate(d / "rs.log", "rs_increase", 18.0),  # f1 at 15 s
        "healthy": _simulate(d / "healthy.log", "healthy", 8.0),
        # f5 at 9 s; 0.4 s later the bearing group is detected and not yet split by the
        # bearing features (they isolate f5 about 1.3 s after the onset)
        "bearing_defect": _simulate(d / "bearing.log", "bearing_defect", 9.4),
    }


def _replay(log: Path) -> ReplayResult:
    args = argparse.Namespace(log=str(log), dbc=None, design=None, config=None, calibration=None)
    return replay_log(log, args)


def _data(log: Path, signals: list[str] | None = None) -> PlotData:
    result = _replay(log)
    diag = result.session.diag
    t0, _ = time_origin(result.windows[0].time - diag.window * diag.assembler.dt)
    traces = decode_signals(result.session.db, list(frames_from_log(log)), signals or [], t0)
    return collect(result, None, traces, title=f"pywinch plot: {log.name}", t0=t0)


def _axes(fig: Figure, label: str) -> Axes:
    found = [ax for ax in fig.axes if ax.get_label() == label]
    assert len(found) == 1, f"no axes {label}: {[a.get_label() for a in fig.axes]}"
    return found[0]


def _lamps(fig: Figure) -> dict[str, Circle]:
    ax = _axes(fig, "lamps")
    return {
        str(p.get_gid())[5:]: p
        for p in ax.patches
        if isinstance(p, Circle) and str(p.get_gid()).startswith("lamp:")
    }


def _texts(ax: Axes) -> list[str]:
    return [t.get_text() for t in ax.texts]


def _rgb(color: str) -> tuple[float, float, float]:
    r, g, b = to_rgb(color)
    return (r, g, b)


def test_the_cli_png_shows_the_fired_residual_and_isolated_fault_lit(
    logs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rs.png"
    assert main(["plot", str(logs["rs_increase"]), "-o", str(out), "--signals", "i_a"]) == 0
    said = capsys.readouterr().out
    assert "fired r9" in said and "result isolated f1" in said
    png = mpimg.imread(str(out))
    # The same figure through the API gives the lamps' positions in the PNG's pixels.
    fig = draw(_data(logs["rs_increase"], ["i_a"]))
    fig.canvas.draw()
    width, height = fig.canvas.get_width_height()
    assert png.shape[:2] == (height, width)
    lamps = _lamps(fig)

    def pixel(name: str) -> np.ndarray:
        x, y = _axes(fig, "lamps").transData.transform(lamps[name].center)
        return np.asarray(png[int(np.rint(height - y)), int(np.rint(x)), :3])

    red, grey = _rgb(COLORS["lit"]), _rgb(COLORS["off"])
    assert np.allclose(pixel("r9"), red, atol=0.03)
    assert np.allclose(pixel("f1"), red, atol=0.03)
    for name in ("r20", "r7", "r11", "f3", "f5"):
        assert np.allclose(pixel(name), grey, atol=0.03), name
    # Not a blank canvas: the residual panels have drawn lines in the window-mean colour.
    raw = np.asarray(_rgb(COLORS["raw"]))
    assert (np.abs(png[:, :, :3] - raw).sum(axis=2) < 0.05).sum() > 500


def test_figure_content_of_a_stator_resistance_fault(logs: dict[str, Path]) -> None:
    data = _data(logs["rs_increase"], ["i_a", "theta_r"])
    fig = draw(data)
    labels = {ax.get_label() for ax in fig.axes}
    for r in ("r20", "r38", "r30", "r7", "r33", "r12", "r11", "r9"):
        assert {f"residual:{r}", f"cusum:{r}"} <= labels
    assert {"signal:i_a", "signal:theta_r", "lamps"} <= labels
    # r9's window means leave the healthy band after the onset at 15 s, before they stay in.
    r9 = next(t for t in data.residuals if t.name == "r9")
    before = r9.raw[(r9.time > 2.0) & (r9.time < 14.9)]
    after = r9.raw[(r9.time > 15.2) & (r9.time < 16.0)]
    assert np.all(np.abs(before[np.isfinite(before)] - r9.mean) < r9.band)
    assert np.all(np.abs(after - r9.mean) > r9.band)
    assert r9.fired_at and 15.0 < r9.fired_at[0] < 15.5
    # the CUSUM panel: the statistic's line and the threshold h as a horizontal line
    cus = _axes(fig, "cusum:r9")
    ys = [np.asarray(line.get_ydata(), dtype=float) for line in cus.get_lines()]
    assert any(len(y) == 2 and np.allclose(y, r9.threshold) for y in ys)
    assert any(len(y) == len(r9.time) and np.nanmax(y) > r9.threshold for y in ys)
    assert cus.get_yscale() == "symlog"
    # fault onset marker labelled with the fault, alarm marker with the residual
    top = _axes(fig, "residual:r20")
    assert "f1 set 15.6" in _texts(top) and "alarm r9" in _texts(top)
    xs = [np.asarray(line.get_xdata(), dtype=float) for line in top.get_lines()]
    assert any(len(x) == 2 and np.allclose(x, 15.0) for x in xs)
    # the lamp panel: r9 and f1 lit, everything else off, the outcome in words
    lamps = _lamps(fig)
    assert set(lamps) == {*data.lamps.residuals, *(f"f{k}" for k in range(1, 16))}
    lit = {n for n, c in lamps.items() if c.get_facecolor()[:3] == _rgb(COLORS["lit"])}
    assert lit == {"r9", "f1"}
    assert any(t.startswith("ISOLATED: f1") for t in _texts(_axes(fig, "lamps")))
    sig = _axes(fig, "signal:i_a")
    assert sig.get_ylabel() == "i_a [A]"


def test_figure_of_a_healthy_log_has_nothing_lit(logs: dict[str, Path]) -> None:
    data = _data(logs["healthy"])
    fig = draw(data, cusum=False)
    assert not any(str(ax.get_label()).startswith("cusum:") for ax in fig.axes)
    assert not [m for m in data.markers if m.kind in ("onset", "raised")]
    lamps = _lamps(fig)
    assert all(c.get_facecolor()[:3] == _rgb(COLORS["off"]) for c in lamps.values())
    assert any(t.startswith("NO FAULT") for t in _texts(_axes(fig, "lamps")))
    for tr in data.residuals:
        assert np.nanmax(tr.cusum) < tr.threshold


def test_a_fault_group_lights_its_candidates_orange(logs: dict[str, Path]) -> None:
    data = _data(logs["bearing_defect"])
    assert data.lamps.outcome == "fault_group"
    fig = draw(data)
    lamps = _lamps(fig)
    orange = {n for n, c in lamps.items() if c.get_facecolor()[:3] == _rgb(COLORS["candidate"])}
    # the bearing-1 faults r20 sees (the pipeline decides which of f4..f7 remain candidates)
    assert orange == set(data.lamps.candidates) and "f5" in orange and len(orange) > 1
    assert orange <= {"f4", "f5", "f6", "f7"}
    # bearing 1's residual pair: what has fired is lit (r21 fires first on this defect)
    lit = {r for r in ("r20", "r21") if lamps[r].get_facecolor()[:3] == _rgb(COLORS["lit"])}
    assert lit and lit <= set(data.lamps.residuals)
    assert any("FAULT GROUP" in t for t in _texts(_axes(fig, "lamps")))


def test_svg_output_carries_the_lamps(logs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "rs.svg"
    args = [str(logs["rs_increase"]), "-o", str(out), "--residuals", "r9,r7", "--no-cusum"]
    assert main(["plot", *args]) == 0
    root = ET.parse(out).getroot()
    assert root.tag.endswith("svg")
    groups = {g.get("id"): g for g in root.iter() if g.get("id", "").startswith("lamp:")}
    assert {"lamp:r9", "lamp:r7", "lamp:f1"} <= set(groups)
    style = " ".join(p.get("style", "") for p in groups["lamp:r9"].iter())
    assert COLORS["lit"] in style
    assert COLORS["lit"] not in " ".join(p.get("style", "") for p in groups["lamp:r7"].iter())


def test_default_output_name_and_no_overwrite(
    logs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "copy.log"
    log.write_bytes(logs["healthy"].read_bytes())
    assert main(["plot", str(log), "--residuals", "r7"]) == 0
    assert (tmp_path / "copy.png").stat().st_size > 10_000
    assert main(["plot", str(log), "--residuals", "r7"]) == 2
    assert "exists (use --force" in capsys.readouterr().err
    assert main(["plot", str(log), "--residuals", "r7", "--force"]) == 0


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--residuals", "r9,r99"], "unknown residual(s) r99; valid: r20, r38"),
        (["--signals", "i_a,bogus"], "unknown signal(s) bogus; valid:"),
        (["-o", "x.jpg"], "unknown figure format '.jpg'"),
    ],
)
def test_bad_names_are_one_line_errors(
    logs: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    message: str,
) -> None:
    extra = [str(tmp_path / e) if e.endswith(".jpg") else e for e in extra]
    assert main(["plot", str(logs["healthy"]), "-o", str(tmp_path / "x.png"), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_missing_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(tmp_path / "nope.log")]) == 2
    assert "nope.log: no such file" in capsys.readouterr().err
