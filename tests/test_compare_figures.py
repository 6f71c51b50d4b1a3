"""The compare figures (``quadjax.viz.plot_compare``): drawn from the CompareResult's own
per-seed values and comparison rows, tied to its config hash (file name, footer, PNG
metadata), with diverged runs never drawn as values."""

from __future__ import annotations

import json

import numpy as np
import pytest

import quadjax as qj
from quadjax.studies._compare import compare
from quadjax.viz import compare_forest, compare_strips, plot_compare
from quadjax.viz._plots_compare import arm_values, headline_metrics

SHORT = qj.Config().set("sim.duration", 1.0)
DETUNED = {"adapt.gamma_p": 0.0, "adapt.gamma_d": 0.0, "adapt.kp0_scale": 0.1, "adapt.kd0_scale": 0.1}
METRICS = ["pos_rms_total", "effort"]


@pytest.fixture(scope="module")
def result():
    # base and detuned are compared; every run of fragile diverges (a tilt limit of 1e-4 rad)
    arms = {"base": {}, "detuned": DETUNED, "fragile": {"sim.tilt_limit": 1e-4}}
    return compare(
        SHORT,
        arms,
        4,
        scenarios=["noise"],
        metrics=METRICS,
        resamples=500,
        allow_other_differences=True,
        progress=False,
    )


def _panels(fig) -> dict:
    return {ax.get_title(): ax for ax in fig.axes}


def test_the_strips_are_the_per_seed_values_and_diverged_runs_are_not_values(result):
    plt = pytest.importorskip("matplotlib.pyplot")
    assert np.all(result.runs[("noise", "fragile")].column("status") == "diverged")
    fig = compare_strips(result, "noise")
    try:
        panels = _panels(fig)
        assert list(panels) == headline_metrics(result) == ["pos_rms_total", "effort", "stable"]
        for metric in METRICS:
            ax = panels[metric]
            for i, arm in enumerate(result.arms):
                (points,) = [c for c in ax.collections if c.get_gid() == f"values:{arm}"]
                xy = np.asarray(points.get_offsets())
                run = result.runs[("noise", arm)]
                ok = np.asarray(run.column("status")) == "ok"
                want = np.asarray(run.column(metric), dtype=float)[ok]
                np.testing.assert_array_equal(xy[:, 1] if xy.size else np.empty(0), want)
                assert np.all(np.abs(xy[:, 0] - i) < 0.5) if xy.size else True
                marks = [ln for ln in ax.get_lines() if ln.get_gid() == f"diverged:{arm}"]
                if arm == "fragile":
                    assert xy.size == 0  # no diverged run drawn as a number
                    (mark,) = marks
                    assert len(mark.get_xdata()) == 4
                    assert mark.get_transform() is not ax.transData  # above the plot area, not at a value
                    assert any(t.get_text() == "4 diverged" for t in ax.texts)
                else:
                    assert not marks and ok.all()
            assert np.all(np.isfinite(ax.get_ylim()))
        stable = panels["stable"]
        for arm in result.arms:
            (points,) = [c for c in stable.collections if c.get_gid() == f"values:{arm}"]
            want, _ = arm_values(result, "noise", arm, "stable")
            np.testing.assert_array_equal(np.asarray(points.get_offsets())[:, 1], want)
        assert result.config_hash in " ".join(t.get_text() for t in fig.texts)
    finally:
        plt.close(fig)


def test_the_forest_is_each_pairs_difference_and_interval_or_not_compared(result):
    plt = pytest.importorskip("matplotlib.pyplot")
    fig = compare_forest(result, "noise")
    try:
        panels = _panels(fig)
        for metric in [*METRICS, "stable"]:
            ax = panels[metric]
            bars = {c.lines[0].get_gid(): c for c in ax.containers}
            for c in result.comparisons:
                if c.metric != metric:
                    continue
                gid = f"pair:{c.a}:{c.b}"
                if c.result is None:  # not compared: text only
                    assert gid not in bars
                    assert "fragile" in (c.a, c.b) and c.verdict.startswith("not compared")
                    assert any(" ".join(t.get_text().split()) == c.verdict for t in ax.texts)
                    continue
                bar = bars[gid]
                assert bar.lines[0].get_xdata()[0] == c.result.mean
                (seg,) = bar.lines[2][0].get_segments()
                assert seg[:, 0] == pytest.approx([c.result.low, c.result.high], rel=1e-12, abs=1e-15)
                assert any(t.get_text() == c.verdict for t in ax.texts)
            compared = sum(c.metric == metric and c.result is not None for c in result.comparisons)
            assert len(bars) == compared
        # the metrics rows of the fragile pairs were not compared, their stable rows were
        assert len(_panels(fig)["pos_rms_total"].containers) == 1
        assert len(_panels(fig)["stable"].containers) == 3
    finally:
        plt.close(fig)


def test_the_files_carry_the_config_hash_in_name_and_metadata(result, tmp_path):
    Image = pytest.importorskip("PIL.Image")
    figs = plot_compare(result, tmp_path)
    tag = result.config_hash[:16]
    assert sorted(p.name for p in figs) == [f"forest_noise_{tag}.png", f"strip_noise_{tag}.png"]
    for p, info in zip(figs, figs.info):
        assert p.exists() and p.parent == tmp_path
        with Image.open(p) as im:
            assert im.text["config_hash"] == result.config_hash
            assert result.config_hash in im.text["Description"]
        assert info["suptitle"].startswith("compare: noise")


SPEC = """\
seeds = 4
scenarios = ["noise", "turbulence"]
metrics = ["pos_rms_total"]
resamples = 500
[set]
"sim.duration" = 1.0
[arms.adaptive]
[arms.detuned]
"adapt.gamma_p" = 0.0
"adapt.gamma_d" = 0.0
"""


def test_the_command_writes_the_figures_and_lists_them(tmp_path, capsys):
    Image = pytest.importorskip("PIL.Image")
    from quadjax.cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert main(["compare", str(spec), "--out", str(out), "--quiet"]) == 0
    study = json.loads((out / "study.json").read_text())
    digest = study["config_hash"]
    names = sorted(study["figures"])
    assert names == sorted(
        f"figures/{k}_{s}_{digest[:16]}.png" for k in ("strip", "forest") for s in ("noise", "turbulence")
    )
    wrote = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("wrote ")]
    assert len(wrote) == 1 and all(n in wrote[0] for n in names)
    for n in names:
        with Image.open(out / n) as im:
            assert im.text["config_hash"] == digest
    bare = tmp_path / "bare"
    assert main(["compare", str(spec), "--out", str(bare), "--quiet", "--no-plots"]) == 0
    assert not (bare / "figures").exists() and "figures" not in json.loads((bare / "study.json").read_text())


def _hand_built():
    """A study on two vehicles, one scenario, three arms, 6 seeds, built from chosen
    per-seed values: arm ``c`` diverged on seeds 1 and 4 (its metric +inf there)."""
    from quadjax.studies._compare import CompareResult, Comparison, paired_difference
    from quadjax.studies._table import SweepResult

    rng = np.random.default_rng(3)
    n, vehicles, arms = 6, ("v1", "v2"), {"a": {}, "b": {}, "c": {}}
    runs, rows = {}, []
    for v in vehicles:
        vals = {arm: rng.normal(1.0 + k, 0.1, size=n) for k, arm in enumerate(arms)}
        status = {arm: np.array(["ok"] * n, dtype=object) for arm in arms}
        status["c"][[1, 4]] = "diverged"
        vals["c"][[1, 4]] = np.inf
        for arm in arms:
            runs[(v, "turbulence", arm)] = SweepResult.from_columns(
                {"status": status[arm].astype(str), "pos_rms_total": vals[arm]}
            )
        for x, y in [("a", "b"), ("a", "c"), ("b", "c")]:
            okx, oky = status[x] == "ok", status[y] == "ok"
            fx, fy = int((~okx).sum()), int((~oky).sum())
            st = paired_difference(okx.astype(float), oky.astype(float), resamples=200, better="higher")
            rows.append(Comparison("turbulence", x, y, "stable", st, fx, fy, n, v))
            res = None if fx or fy else paired_difference(vals[x], vals[y], resamples=200)
            rows.append(Comparison("turbulence", x, y, "pos_rms_total", res, fx, fy, n, v))
    digest = "0123456789abcdef" * 4
    return CompareResult(arms, ("turbulence",), tuple(range(n)), ("pos_rms_total",), runs, rows, digest, 0.95, vehicles)


def test_a_partly_diverged_arm_shows_only_its_finished_runs_per_vehicle(tmp_path):
    plt = pytest.importorskip("matplotlib.pyplot")
    res = _hand_built()
    for v in res.vehicles:
        fig = compare_strips(res, "turbulence", v)
        try:
            ax = _panels(fig)["pos_rms_total"]
            (pts,) = [c for c in ax.collections if c.get_gid() == "values:c"]
            want = res.runs[(v, "turbulence", "c")].column("pos_rms_total")[[0, 2, 3, 5]]
            np.testing.assert_array_equal(np.asarray(pts.get_offsets())[:, 1], want)
            (mark,) = [ln for ln in ax.get_lines() if ln.get_gid() == "diverged:c"]
            assert len(mark.get_xdata()) == 2 and any(t.get_text() == "2 diverged" for t in ax.texts)
            assert np.all(np.isfinite(ax.get_ylim()))
        finally:
            plt.close(fig)
    with pytest.raises(KeyError, match="give vehicle="):
        compare_strips(res, "turbulence")
    names = sorted(p.name for p in plot_compare(res, tmp_path))
    assert names == sorted(
        f"{k}_turbulence_{v}_0123456789abcdef.png" for k in ("strip", "forest") for v in ("v1", "v2")
    )
