"""The CLI's figures: 0.1.0 file names, units on every axis, the reference drawn on top, log
error panels, gains normalised by k*, a sensible 3-D z range, one colour scale for the
heatmaps of all mechanisms, scatter plots for random designs, vector output."""

from __future__ import annotations

import re

import numpy as np
import pytest

import quadjax as qj
import quadjax.viz as qp
from quadjax.viz._plots import plot_paper, plot_run, plot_sweep

SHORT = ["sim.duration=1.0"]
UNIT = re.compile(r"\[[^\]]+\]")  # "[m]", "[deg]", "[-]", ...
PAPER_FILES = ["fig04_x", "fig05_y", "fig06_top", "fig07_3d", "fig08_pitch", "fig09_roll", "fig10_yaw"] + [
    f"fig{11 + 4 * k + j:02d}_{m}_{kind}"
    for k, m in enumerate(("mit", "mit_sm", "mit_twisting", "mit_hosm"))
    for j, kind in enumerate(("control", "cost", "kp", "kd"))
]


@pytest.fixture(scope="module")
def paper_run():
    configs = qj.config.load_paper_configs(None, SHORT, preset="paper")
    configs = {m: configs[m] for m in ("mit", "mit_sm", "mit_twisting", "mit_hosm")}  # the 0.1.0 figure numbers
    results, logs = qj.run_paper(configs)
    return configs, logs


@pytest.fixture(scope="module")
def paper_figs(paper_run, tmp_path_factory):
    configs, logs = paper_run
    return plot_paper(logs, tmp_path_factory.mktemp("paper"), configs=configs)


def _by_name(figs):
    return {p.stem: (p, info) for p, info in zip(figs, figs.info)}


def test_paper_files_keep_the_0_1_0_names(paper_figs):
    names = _by_name(paper_figs)
    for stem in PAPER_FILES:
        assert stem in names, stem
        assert names[stem][0].suffix == ".png" and names[stem][0].stat().st_size > 5000


def test_every_axis_has_a_unit(paper_figs):
    for p, info in zip(paper_figs, paper_figs.info):
        for ax in info["axes"]:
            assert UNIT.search(ax["ylabel"]), (p.name, ax["ylabel"])
            assert UNIT.search(ax["xlabel"]) or ax["xlabel"] == "", (p.name, ax["xlabel"])
            if "zlabel" in ax:
                assert UNIT.search(ax["zlabel"]), p.name
        assert any(UNIT.search(ax["xlabel"]) for ax in info["axes"]), p.name  # the shared time axis is labelled


def test_reference_on_top_and_log_error_panels(paper_figs):
    names = _by_name(paper_figs)
    for stem in ("fig04_x", "fig05_y", "fig06_top", "fig08_pitch", "fig09_roll", "fig10_yaw"):
        axes = names[stem][1]["axes"]
        lines = axes[0]["lines"]
        ref = [z for lab, z, ls in lines if ls == "--"]
        curves = [z for lab, z, ls in lines if ls == "-" and lab not in ("start",)]
        assert len(ref) == 1 and len(curves) >= 4, (stem, lines)
        assert ref[0] > max(curves), (stem, lines)
        if stem != "fig06_top":
            assert len(axes) == 2 and axes[1]["yscale"] == "log", stem
            assert len(axes[1]["lines"]) == len(curves), stem


def test_control_figures_show_the_steady_state(paper_figs):
    info = _by_name(paper_figs)["fig11_mit_control"][1]
    assert len(info["axes"]) == 6 and "after the start-up" in info["axes"][1]["title"]


def test_gains_normalised_by_the_ideal_gains(paper_run, paper_figs):
    configs, logs = paper_run
    cfg = configs["mit"]
    kp, kd = qp.gain_ratios(logs["mit"], cfg)
    # at t = 0 the gains are kp0_scale, kd0_scale times the ideal ones (independent of the plot code)
    np.testing.assert_allclose(kp[0], np.asarray(cfg.adapt.kp0_scale, float), rtol=1e-5)
    np.testing.assert_allclose(kd[0], np.asarray(cfg.adapt.kd0_scale, float), rtol=1e-5)
    # k* in the logged units: ωn²/C2 and (2ζωn − C1)/C2 with C2 from the vehicle
    C2 = np.asarray(qj.core.c2(cfg.quad), float)
    wn, z = np.asarray(cfg.reference.omega_n, float), np.asarray(cfg.reference.zeta, float)
    np.testing.assert_allclose(np.asarray(logs["mit"].kp)[-1] / kp[-1], wn**2 / C2, rtol=1e-5)
    np.testing.assert_allclose(
        np.asarray(logs["mit"].kd)[-1] / kd[-1], (2 * z * wn - float(cfg.quad.c1)) / C2, rtol=1e-5
    )
    info = _by_name(paper_figs)["fig13_mit_kp"][1]
    assert all("[-]" in ax["ylabel"] for ax in info["axes"])


def test_3d_view_has_a_sensible_z_range(paper_figs):
    ax = _by_name(paper_figs)["fig07_3d"][1]["axes"][0]
    lo, hi = ax["zlim"]
    assert hi - lo >= 1.0 - 1e-9 and lo <= 1.0 <= hi


def test_run_figures_svg(paper_run, tmp_path):
    configs, logs = paper_run
    figs = plot_run(logs["mit_hosm"], tmp_path, "MIT-HOSM", cfg=configs["mit_hosm"], fmt="svg")
    assert sorted(p.name for p in figs) == sorted(
        f"{n}.svg" for n in ("tracking", "top_view", "angles", "control", "gains")
    )
    for p in figs:
        assert p.read_text()[:200].lstrip().startswith("<?xml") and "<svg" in p.read_text()[:2000]
    with pytest.raises(qj.ConfigError, match="--format"):
        plot_run(logs["mit"], tmp_path, fmt="jpeg")


@pytest.fixture(scope="module")
def grid_sweep():
    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": 0.5})
    spec = qj.SweepSpec(
        (
            qj.SweepParam("adapt.gamma_p[1]", low=0.1, high=10, scale="log", num=2),
            qj.SweepParam("reference.omega_n[1]", low=3, high=6, num=2),
        ),
        design="grid",
        mechanisms=("mit", "mit_sm"),
    )
    return cfg, spec, qj.sweep(cfg, spec, progress=False)


def test_heatmaps_share_one_colour_scale(grid_sweep, tmp_path):
    cfg, spec, res = grid_sweep
    figs = plot_sweep(res, spec, tmp_path, "l2_e_pitch", cfg=cfg)
    assert sorted(p.name for p in figs) == ["heatmap_mit_l2_e_pitch.png", "heatmap_mit_sm_l2_e_pitch.png"]
    clims = [info["axes"][0]["clim"][0] for info in figs.info]
    assert clims[0] == clims[1]
    v = res.column("l2_e_pitch").astype(float)[res.column("status") == "ok"]
    np.testing.assert_allclose(clims[0], (v.min(), v.max()))
    ax = figs.info[0]["axes"][0]
    assert ax["xlabel"] == "adapt.gamma_p[1] [" + qj.config.field_meta(cfg, "adapt.gamma_p")["unit"] + "]"
    assert ax["ylabel"] == "reference.omega_n[1] [rad/s]"


def test_random_design_scatter_and_ecdf(tmp_path):
    cfg = qj.apply_overrides(qj.paper(), {"sim.duration": 0.5})
    spec = qj.SweepSpec(
        (qj.SweepParam("mechanism.beta_p[1]", low=0.01, high=1, scale="log"),),
        design="lhs",
        samples=4,
        mechanisms=("mit_sm",),
    )
    res = qj.sweep(cfg, spec, progress=False)
    figs = plot_sweep(res, spec, tmp_path, "l2_e_pitch", cfg=cfg, fmt="pdf")
    assert [p.name for p in figs] == ["scatter_l2_e_pitch.pdf", "ecdf_l2_e_pitch.pdf"]
    assert figs[0].read_bytes()[:4] == b"%PDF"
    ax = figs.info[0]["axes"][0]
    assert ax["xlabel"] == "mechanism.beta_p[1] [rad]" and ax["ylabel"] == "pitch L2[e] [deg]" and ax["xscale"] == "log"
    assert len(ax["lines"]) >= 1


def test_statistics_helpers():
    x, f = qp.ecdf([3.0, np.nan, 1.0, 2.0])
    np.testing.assert_array_equal(x, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(f, [1 / 3, 2 / 3, 1.0])
    q = qp.quantile_summary(np.arange(101.0))
    assert q["n"] == 101 and q["p10"] == 10.0 and q["p50"] == 50.0 and q["p90"] == 90.0
    norm = qp.shared_norm([np.array([1.0, 2.0]), np.array([[np.nan, 500.0]])])
    assert (norm.vmin, norm.vmax) == (1.0, 500.0) and type(norm).__name__ == "LogNorm"
    assert qp.index_label("l2_u_roll") == "roll L2[u] [rad²/s²]"


def test_cli_format_svg(tmp_path):
    from quadjax.cli._cli import main

    out = tmp_path / "run"
    assert main(["simulate", "--set", "sim.duration=0.5", "--out", str(out), "--format", "svg"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"tracking.svg", "top_view.svg", "angles.svg", "control.svg", "gains.svg"} <= names
    assert not any(n.endswith(".png") for n in names)
    assert "<svg" in (out / "gains.svg").read_text()[:3000]
