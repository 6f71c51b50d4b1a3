"""Failure is first-class in the studies: no ranking, quantile, sensitivity index, table or
figure of a sweep, robustness or sensitivity study compares a diverged run's truncated
indices with a healthy run's, and each says how many runs diverged (issue 15).

Most tests build a small ``SweepResult`` by hand (known values, no simulation); one
module-scoped sweep through the command line (2 mechanisms x 6 members, 0.5 s) gives real
diverged members, whose indices cover only the time before they failed."""

import csv
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import quadjax as qj
import quadjax.viz as qp
from quadjax import SweepParam, SweepSpec
from quadjax.cli._cli import main
from quadjax.studies import METRIC_COLUMNS
from quadjax.studies._robust import RobustnessReport, report_markdown, summarise
from quadjax.studies._table import SweepResult
from quadjax.viz._plots_study import best_table, plot_robustness, plot_sweep

# --------------------------------------------------------------------------- helpers


def _result(keys, members, mechanisms=("mit",), diverged="truncated") -> SweepResult:
    """A sweep table by hand: ``members`` = [(params, l2_e_pitch, fail_time, reason)] per
    mechanism; every other index is ``l2_e_pitch`` too.  A diverged member's indices are
    its truncated values (``diverged="truncated"``, as 08e56d0 stores them) or +inf
    (``"inf"``, issue 15's design); the studies must be right with both."""
    columns = ["mechanism", "member", *keys, *METRIC_COLUMNS, "status"]
    rows = []
    for mech in mechanisms:
        for i, (params, value, fail_time, reason) in enumerate(members):
            value = INF if diverged == "inf" and np.isfinite(fail_time) else value
            metrics = {c: float(value) for c in METRIC_COLUMNS}
            metrics.update(fail_time=float(fail_time), fail_reason=reason)
            status = "ok" if np.isinf(fail_time) else "diverged"
            rows.append([mech, i, *map(float, params), *(metrics[c] for c in METRIC_COLUMNS), status])
    return SweepResult(columns, rows)


INF = float("inf")
MIT = ("mit",)
# member 1 diverged early with a tiny truncated index, member 3 later: neither may be "best"
ONE_KEY = [
    ((1.0,), 2.0, INF, "none"),
    ((2.0,), 0.01, 0.12, "gain"),
    ((3.0,), 1.0, INF, "none"),
    ((4.0,), 0.5, 0.40, "rate"),
]


def _lines(info) -> list[str]:
    return [label for ax in info["axes"] for label, *_ in ax["lines"]]


def _ranked(md: str, heading: str) -> list[int]:
    """The member numbers of the table under ``## heading (``, in their order."""
    section = md.split(f"## {heading} (")[1].split("\n## ")[0]
    table = [[c.strip() for c in r.strip().strip("|").split("|")] for r in section.splitlines() if r.startswith("|")]
    col = table[0].index("member")
    return [int(r[col]) for r in table[2:]]


def _load_csv(path) -> SweepResult:
    with open(path) as f:
        rows = list(csv.reader(f))
    cols, out = rows[0], []
    text = {"mechanism", "fail_reason", "status"}
    for r in rows[1:]:
        out.append([v if c in text else int(v) if c == "member" else float(v) for c, v in zip(cols, r)])
    return SweepResult(cols, out)


SPEC = """
mechanisms = ["mit", "mit_sm"]
[set]
"sim.duration" = 0.5
[params."adapt.gamma_p"]
values = [1e3, 1e6, 1e10]
[params."adapt.gamma_d"]
values = [1e3, 1e10]
"""


@pytest.fixture(scope="module")
def cli_sweep(tmp_path_factory):
    """One real sweep through the command line; γ = 1e10 makes members diverge within 0.4 s."""
    d = tmp_path_factory.mktemp("study")
    (d / "spec.toml").write_text(SPEC)
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["sweep", str(d / "spec.toml"), "--out", str(d / "out"), "--quiet"])
    assert rc == 0
    spec = qj.studies.load_sweep_spec(d / "spec.toml")[1]
    return d, spec, _load_csv(d / "out" / "results.csv"), buf.getvalue()


# ------------------------------------------------------------- 1. --index and ranking


def test_non_numeric_index_is_refused_before_anything_runs(tmp_path, capsys):
    (tmp_path / "spec.toml").write_text(SPEC)
    out = tmp_path / "out"
    rc = main(["sweep", str(tmp_path / "spec.toml"), "--index", "fail_reason", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("quadjax: error: --index = 'fail_reason'"), err
    allowed = err[0].split("must be one of", 1)[1]
    assert "fail_time" in allowed and "fail_reason" not in allowed and "l2_e_pitch" in allowed
    assert not out.exists()
    with pytest.raises(qj.ConfigError, match="fail_reason"):
        spec = SweepSpec((SweepParam("quad.c1", values=(1.0, 2.0, 3.0, 4.0)),), mechanisms=MIT)
        best_table(_result(["quad.c1"], ONE_KEY), spec, "fail_reason")


def test_best_md_and_console_count_diverged_and_rank_healthy_members_only(cli_sweep):
    d, spec, res, stdout = cli_sweep
    best = (d / "out" / "best.md").read_text()
    mech, ok = res.column("mechanism"), res.column("status") == "ok"
    pitch = res.column("l2_e_pitch").astype(float)
    for m, label in (("mit", "MIT"), ("mit_sm", "MIT-SM")):
        sel = mech == m
        n_bad = int((sel & ~ok).sum())
        assert 0 < n_bad < 6, "the spec must give both healthy and diverged members"
        healthy = np.nonzero(sel & ok)[0]
        best_i = healthy[np.argmin(pitch[healthy])]
        assert f"## {label} ({n_bad} of 6 diverged)" in best
        console = next(ln for ln in stdout.splitlines() if ln.strip().startswith(label + " "))
        assert f"{n_bad} of 6 diverged" in console and f"member {res.rows[best_i][1]} " in console, console
        assert _ranked(best, label) == [res.rows[i][1] for i in healthy[np.argsort(pitch[healthy], kind="stable")]]
    # a diverged member's index in the table is +inf (its truncated value never reaches a ranking)
    assert np.all(np.isposinf(pitch[~ok])) and np.all(np.isfinite(pitch[ok]))
    assert f"Over all mechanisms: {int((~ok).sum())} of 12 members diverged." in best


def test_fail_time_ranks_the_latest_failure_best_healthy_first(cli_sweep):
    _, spec, res, _ = cli_sweep
    md = best_table(res, spec, "fail_time")
    mech, ok, ft = res.column("mechanism"), res.column("status") == "ok", res.column("fail_time").astype(float)
    rows = np.nonzero(mech == "mit")[0]
    expect = [res.rows[i][1] for i in rows[ok[rows]]]  # never diverged, member order
    bad = rows[~ok[rows]]
    expect += [res.rows[i][1] for i in bad[np.argsort(-ft[bad], kind="stable")]]  # then latest failure first
    assert _ranked(md, "MIT") == expect
    assert "| never |" in md.split("## MIT (")[1]
    from quadjax.viz._plots_study import sweep_summary

    lines = sweep_summary(res, spec, "fail_time")
    first = bad[np.argmin(ft[bad])]
    assert f"earliest failure: member {res.rows[first][1]} at {ft[first]:.4g} s" in lines[0]


def test_fail_time_heatmap_colours_the_failures_and_marks_healthy_cells(cli_sweep, tmp_path):
    _, spec, res, _ = cli_sweep
    figs = plot_sweep(res, spec, tmp_path, "fail_time")
    mech, ok, ft = res.column("mechanism"), res.column("status") == "ok", res.column("fail_time").astype(float)
    info = figs.info[0]["axes"][0]  # mit
    assert "never diverged" in _lines(figs.info[0]) and "diverged" not in _lines(figs.info[0])
    bad = ft[~ok]
    np.testing.assert_allclose(info["clim"][0], (bad.min(), bad.max()))
    assert f"({int(((mech == 'mit') & ~ok).sum())} of 6 diverged)" in info["title"]


# ------------------------------------------------------------------- 2. axis scales


def test_explicit_values_spanning_decades_get_a_log_axis_never_below_zero(tmp_path):
    keys = ["adapt.gamma_p", "quad.c1"]
    pts = [(g, c) for g in (5e4, 1e9) for c in (0.0, 0.5, 1.0)]
    res = _result(keys, [(p, 1.0 + i, INF, "none") for i, p in enumerate(pts)])
    spec = SweepSpec(
        (SweepParam("adapt.gamma_p", values=(5e4, 1e9)), SweepParam("quad.c1", values=(0.0, 0.5, 1.0))), mechanisms=MIT
    )
    ax = plot_sweep(res, spec, tmp_path, "l2_e_pitch").info[0]["axes"][0]
    assert ax["xscale"] == "log" and ax["xlim"][0] > 0
    assert ax["yscale"] == "linear" and ax["ylim"][0] >= 0.0  # c1 >= 0: no cell reaches below 0
    # one key: the scatter's axis follows the same rule
    spec1 = SweepSpec((SweepParam("adapt.gamma_p", values=(5e4, 1e6, 1e9)),), mechanisms=MIT)
    res1 = _result(["adapt.gamma_p"], [((g,), 1.0, INF, "none") for g in (5e4, 1e6, 1e9)])
    sc = plot_sweep(res1, spec1, tmp_path, "l2_e_pitch").info[0]["axes"][0]
    assert sc["xscale"] == "log"
    assert not qp.axis_log([1.0, 2.0, 3.0]) and qp.axis_log([1e3, 1e4])


# -------------------------------------------------------------- 3. matplotlib backend


def test_plot_helpers_never_change_the_backend_and_the_cli_picks_agg():
    code = textwrap.dedent("""
        import matplotlib
        before = matplotlib.get_backend()
        import quadjax as qj, quadjax.viz
        from quadjax import SweepParam, SweepSpec
        from quadjax.studies import METRIC_COLUMNS
        from quadjax.studies._table import SweepResult
        import tempfile
        cols = ["mechanism", "member", "quad.c1", *METRIC_COLUMNS, "status"]
        rows = [["mit", i, float(i), *([1.0 + i] * (len(METRIC_COLUMNS) - 2)), float("inf"), "none", "ok"]
                for i in range(3)]
        spec = SweepSpec((SweepParam("quad.c1", values=(0.0, 1.0, 2.0)),), mechanisms=("mit",))
        qj.viz.plot_sweep(SweepResult(cols, rows), spec, tempfile.mkdtemp())
        print(before, matplotlib.get_backend())
    """)
    env = dict(os.environ, MPLBACKEND="svg")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["svg", "svg"], r.stdout
    cli = (
        "import matplotlib; from quadjax.cli._cli import main; main(['sweep', 'missing.toml', '--out', 'x']); "
        "print(matplotlib.rcParams._get_backend_or_none())"
    )
    env.pop("MPLBACKEND")
    r = subprocess.run([sys.executable, "-c", cli], env=env, capture_output=True, text=True, timeout=300)
    assert r.stdout.split()[-1].lower() == "agg", (r.stdout, r.stderr)


# ------------------------------------------------------------------ 4. sensitivity


def test_sobol_with_one_input_has_indices_of_the_right_shape():
    s1, st = qj.studies.sobol_uniform(lambda x: np.vstack([x[0], x[0] ** 2]), [0.0], [1.0], 64)
    assert s1.shape == (2, 1) and st.shape == (2, 1)
    np.testing.assert_allclose(s1, 1.0, atol=0.1)  # one input explains all the variance


def test_sensitivity_with_one_parameter_runs_elasticities_and_says_why_no_sobol():
    cfg = qj.apply_overrides(qj.paper("mit"), {"sim.duration": 0.5})
    rep = qj.sensitivity(cfg, ["mit"], ["adapt.gamma_p"], samples=8)
    el, so = rep["mit"]["elasticities"], rep["mit"]["sobol"]
    assert el["ok"] and np.isfinite(np.asarray(el["elasticity"], dtype=float)[1, 0])  # l2_e_pitch
    assert so["runs"] == 0 and "one parameter" in so["note"]
    assert np.all(np.isnan(np.asarray(so["total_order"], dtype=float)))
    assert "one parameter" in qj.cli.sensitivity_markdown(rep)


def test_sensitivity_never_mixes_diverged_runs_into_its_indices():
    base = qj.apply_overrides(qj.paper("mit"), {"sim.duration": 0.5})
    bad = qj.apply_overrides(base, {"adapt.gamma_p": 1e10, "adapt.gamma_d": 1e10})  # diverges at 0.12 s
    el = qj.studies.elasticities(bad, ["adapt.gamma_p", "adapt.k_theta"])
    assert not el["ok"] and np.all(np.isnan(np.asarray(el["elasticity"], dtype=float)))
    assert 0 < el["fail_time"] < 0.5
    assert json.loads(qj.config.dumps_strict(el))["elasticity"][1] == [None, None]
    # γd up to 5e10: some runs of the design diverge, the others do not
    so = qj.studies.sobol(base, ["adapt.gamma_d", "adapt.k_theta"], samples=8, ranges={"adapt.gamma_d": (1.0, 1e6)})
    assert 0 < so["diverged"] < so["runs"] == 32 and so["diverged_fraction"] == so["diverged"] / 32
    assert np.all(np.isnan(np.asarray(so["first_order"], dtype=float)))
    assert np.all(np.isnan(np.asarray(so["total_order"], dtype=float)))
    assert f"{so['diverged']} of 32 runs" in so["note"]
    assert np.isfinite(so["divergence"]["total_order"][0])  # which parameter decides stability: still given


# ------------------------------------------------------------------- 5. robustness


@pytest.mark.parametrize("diverged", ["truncated", "inf"])
def test_robustness_quantiles_count_diverged_runs_as_worse_than_any_stable_run(tmp_path, diverged):
    keys = ["plant.mass"]
    members = [
        ((1.0,), 1.0, INF, "none"),
        ((1.1,), 2.0, INF, "none"),
        ((1.2,), 0.01, 0.2, "gain"),
        ((1.3,), 0.02, 0.3, "rate"),
    ]
    res = _result(keys, members, diverged=diverged)
    s = summarise(res, ["mit"], keys, bound=10.0)["mit"]
    pitch = s["indices"]["l2_e_pitch"]
    assert pitch["median"] == INF and pitch["p90"] == INF  # half the runs diverged: never 0.015 or 1.5
    assert s["stable"] == 0.5 and s["diverged"] == 2
    assert pitch["stable"]["median"] == 1.5 and pitch["stable"]["n"] == 2
    assert [w["member"] for w in s["worst"][:2]] == [2, 3]  # diverged first, earliest failure first
    assert s["worst"][0]["fail_reason"] == "gain" and s["worst"][0]["pos_rms_total"] == INF
    md = report_markdown(RobustnessReport(res, {"mit": s}, keys), [])
    assert "| ∞ | ∞ |" in md and "**DIVERGED**" in md and "MIT (2 of 4 diverged)" in md
    figs = plot_robustness(res, ["mit"], tmp_path)
    assert "MIT (2 of 4 diverged)" in _lines(figs.info[0])  # the ECDF's legend
    assert "2 diverged runs not drawn" in figs.info[1]["suptitle"]
    q = qp.quantile_summary([1.0, 2.0, INF, INF])
    assert q["p50"] == INF and q["n_inf"] == 2 and q["p10"] < 2.0


# ------------------------------------------------------------------- 6. legends


@pytest.mark.parametrize("diverged", ["truncated", "inf"])
def test_sweep_figures_mark_diverged_members_in_legends_and_titles(tmp_path, diverged):
    res = _result(["quad.c1"], ONE_KEY, diverged=diverged)
    md = best_table(res, SweepSpec((SweepParam("quad.c1", values=(1.0, 2.0, 3.0, 4.0)),), mechanisms=MIT))
    assert (
        _ranked(md, "MIT") == [2, 0] and "Diverged (not ranked): members 1, 3; earliest member 1 at 0.12 s (gain)" in md
    )
    spec = SweepSpec((SweepParam("quad.c1", values=(1.0, 2.0, 3.0, 4.0)),), mechanisms=MIT)
    scatter, ecdf = plot_sweep(res, spec, tmp_path, "l2_e_pitch").info
    assert "MIT (2 of 4 diverged)" in _lines(ecdf) and "MIT (2 of 4 diverged)" in _lines(scatter)
    assert "2 of 4 members diverged" in scatter["suptitle"]
    x, f = qp.ecdf([1.0, 2.0, INF, INF], count_inf=True)  # the curve ends at the stable fraction
    np.testing.assert_allclose(f, [0.25, 0.5])
    grid = _result(
        ["quad.c1", "quad.mass"],
        [((c, m), 1.0, INF if c < 2 else 0.3, "none" if c < 2 else "angle") for c in (1.0, 2.0) for m in (1.0, 2.0)],
        diverged=diverged,
    )
    gspec = SweepSpec(
        (SweepParam("quad.c1", values=(1.0, 2.0)), SweepParam("quad.mass", values=(1.0, 2.0))), mechanisms=MIT
    )
    ax = plot_sweep(grid, gspec, tmp_path, "l2_e_pitch").info[0]["axes"][0]
    assert "(2 of 4 diverged)" in ax["title"] and "diverged" in [label for label, *_ in ax["lines"]]


def test_robustness_command_reports_diverged_runs_everywhere(tmp_path, capsys):
    out = tmp_path / "rob"
    argv = [
        "robustness",
        "--mechanisms",
        "mit",
        "--samples",
        "8",
        "--seed",
        "3",
        "--set",
        "sim.duration=0.5",
        "--perturb",
        "adapt.gamma_d=loguniform:1e3:1e10",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    console = capsys.readouterr().out
    res = _load_csv(out / "results.csv")
    ok = res.column("status") == "ok"
    n_bad = int((~ok).sum())
    assert 0 < n_bad < 8, "the range must give both stable and diverged runs"
    row = next(ln for ln in console.splitlines() if ln.startswith("MIT "))
    assert row.split()[1:3] == [f"{100 * ok.mean():.1f}%", str(n_bad)], row
    rep = json.loads((out / "report.json").read_text())["summary"]["mit"]
    assert rep["diverged"] == n_bad
    pitch = res.column("l2_e_pitch").astype(float)
    expect = np.quantile(np.where(ok, pitch, np.inf), 0.9, method="higher")  # +inf once > 10 % diverged
    assert (rep["indices"]["l2_e_pitch"]["p90"] is None) == (expect == np.inf)
    assert rep["indices"]["l2_e_pitch"]["stable"]["max"] == pytest.approx(pitch[ok].max())
    md = (out / "report.md").read_text()
    assert f"### MIT ({n_bad} of 8 diverged)" in md and md.count("**DIVERGED**") == min(n_bad, 5)
