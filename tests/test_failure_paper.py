"""Failure is first-class in the paper comparison and in ``simulate``'s outputs (issue 15):
a diverged mechanism is marked in the console, ``tables.md``, ``tables.json``,
``metrics.json`` and the figures; an ordering or convergence claim naming it is
undecided; a convergence that never happened is "never" (None / null), not the horizon;
ties decide nothing."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

import quadjax as qj
from quadjax.cli._cli import main
from quadjax.studies import _paper
from quadjax.studies._paper import CONVERGENCE_TOL
from quadjax.viz import _plots

# The case: at γp = γd = 3e7 MIT diverges (gain) at 0.417 s, MIT-Twisting (rate)
# at 3.591 s and MIT-HOSM (rate) at 1.129 s; MIT-SM finishes.
GAMMA = ["adapt.gamma_p=3e7", "adapt.gamma_d=3e7", "sim.duration=5"]
DIVERGED = {"mit": ("gain", 0.417), "mit_twisting": ("rate", 3.591), "mit_hosm": ("rate", 1.129)}
LABEL = {"mit": "MIT", "mit_sm": "MIT-SM", "mit_twisting": "MIT-Twisting", "mit_hosm": "MIT-HOSM"}
AXES = ("roll", "pitch", "yaw")


@pytest.fixture(scope="module")
def gamma_run():
    results, logs = qj.run_paper(qj.config.load_paper_configs(None, GAMMA, preset="paper"))
    return results, logs, qj.studies.ordering_claims(results)


# --- convergence_time: a convergence that did not happen is None ----------------------------


def test_convergence_time_is_none_when_it_never_settles():
    t = np.arange(6) * 0.5  # 0 .. 2.5 s
    assert qj.studies.convergence_time(t, [0.2, 0.1, 0.06, 0.04, 0.01, 0.0]) == 1.5  # last |e| > tol at 1.0 s
    assert qj.studies.convergence_time(t, [0.01, -0.2, 0.0, 0.0, 0.0, 0.0]) == 1.0  # the sign does not matter
    assert qj.studies.convergence_time(t, np.zeros(6)) == 0.0  # within tol from the start
    assert qj.studies.convergence_time(t, [0.2, 0.1, 0.0, 0.0, 0.0, 0.06]) is None  # still out at the end: never
    assert qj.studies.convergence_time(t, [0.0, 0.0, 0.0, 0.0, 0.0, np.nan]) is None  # NaN is not converged
    assert qj.studies.convergence_time(t, [0.0] * 5 + [CONVERGENCE_TOL]) == 0.0  # |e| = tol counts as within


# --- claims on hand-made results ----------------------------------------------------------


def _res(l2e=1.0, l2u=1.0, tx=1.0, ty=1.0, fail=None):
    """A run_paper entry: the same value on every axis; ``fail``: (reason, time) if diverged."""
    r = dict(
        l2_e={a: l2e for a in AXES},
        l2_ec={a: l2e for a in AXES},
        l2_u={a: l2u for a in AXES},
        pos_rms=dict(x=0.1, y=0.1, z=0.0),
        t_conv_x=tx,
        t_conv_y=ty,
        status="ok",
        ok=True,
        fail_time=math.inf,
        fail_reason="none",
    )
    if fail:
        r.update(status="diverged", ok=False, fail_reason=fail[0], fail_time=fail[1])
    return r


def _healthy_ordered():
    """Every table claim on pitch/roll holds (MIT > SM > Twisting > HOSM), yaw's do not."""
    return {m: _res(l2e=4.0 - k, l2u=4.0 - k, tx=1.0 + k, ty=1.0 + k) for k, m in enumerate(LABEL)}


def test_a_claim_naming_a_diverged_mechanism_is_undecided():
    results = _healthy_ordered()
    results["mit"] = _res(l2e=9.0, l2u=9.0, tx=0.1, ty=0.1, fail=("gain", 0.417))  # "best" numbers, but diverged
    claims = qj.studies.ordering_claims(results)
    assert len(claims) == 8
    for c in claims:  # every claim names MIT
        assert c["holds"] is None and c["status"] == "undecided", c
        assert c["why"] == "MIT diverged (gain) at 0.417 s", c
        assert _paper.claim_verdict(c) == "undecided (MIT diverged (gain) at 0.417 s)"
    assert claims[0]["ours"] == "MIT-SM > MIT-Twisting > MIT-HOSM (MIT diverged)"
    md = qj.studies.tables_markdown(results, claims)
    assert "| yes |" not in md and "| no |" not in md and "0 hold, 0 fail, 8 undecided (of 8)" in md


def test_claims_on_healthy_runs_still_decide():
    claims = {c["id"]: c for c in qj.studies.ordering_claims(_healthy_ordered())}
    assert claims["pitch_error"]["holds"] is True and claims["pitch_error"]["status"] == "holds"
    assert claims["yaw_error"]["holds"] is False and claims["yaw_error"]["status"] == "fails"
    assert claims["hosm_fastest_x"]["holds"] is False  # HOSM at 4 s, MIT at 1 s
    assert all(c["why"] is None for c in claims.values())


@pytest.mark.parametrize(
    "times, holds, why",
    [
        ({"mit": None, "mit_sm": None, "mit_twisting": None, "mit_hosm": 2.0}, True, None),  # only HOSM converges
        ({"mit": 1.0, "mit_sm": None, "mit_twisting": None, "mit_hosm": 2.0}, False, None),
        ({"mit": None, "mit_sm": 3.0, "mit_twisting": None, "mit_hosm": None}, False, None),  # HOSM never: fails
        (
            {"mit": None, "mit_sm": None, "mit_twisting": None, "mit_hosm": None},
            None,
            "no mechanism converges within the horizon",
        ),
        (
            {"mit": 3.99, "mit_sm": 3.99, "mit_twisting": 5.0, "mit_hosm": 3.99},
            None,
            "MIT-HOSM ties with MIT, MIT-SM at 3.99 s",
        ),  # a tie is not a decided claim
        ({"mit": 3.0, "mit_sm": 3.99, "mit_twisting": 5.0, "mit_hosm": 3.99}, False, None),  # beaten outright
    ],
)
def test_convergence_claims_compare_never_and_ties_honestly(times, holds, why):
    results = {m: _res(tx=t, ty=t) for m, t in times.items()}
    conv = [c for c in qj.studies.ordering_claims(results) if c["id"].startswith("hosm_fastest")]
    assert [c["holds"] for c in conv] == [holds, holds]
    assert [c["why"] for c in conv] == [why, why]
    md = qj.studies.tables_markdown(results, qj.studies.ordering_claims(results))
    cells = [c for m in times for c in _rows(md, LABEL[m])[3][3:]]  # t_conv x, y in the position table
    assert cells.count("never") == 2 * sum(t is None for t in times.values())


def test_a_tie_in_a_table_claim_is_undecided_and_a_reversal_fails():
    results = _healthy_ordered()
    results["mit_twisting"]["l2_e"]["pitch"] = results["mit_hosm"]["l2_e"]["pitch"]
    claims = {c["id"]: c for c in qj.studies.ordering_claims(results)}
    assert claims["pitch_error"]["holds"] is None and claims["pitch_error"]["why"] == "tie: MIT-Twisting = MIT-HOSM"
    results["mit"]["l2_e"]["pitch"] = 0.5  # MIT now below MIT-SM: the claim fails whatever the tie
    assert {c["id"]: c for c in qj.studies.ordering_claims(results)}["pitch_error"]["holds"] is False


# --- the case, in Python ----------------------------------------------------------


def test_the_diverged_mechanisms_are_marked_in_the_results(gamma_run):
    results, _, _ = gamma_run
    for m, (reason, t) in DIVERGED.items():
        r = results[m]
        assert (r["status"], r["ok"], r["fail_reason"]) == ("diverged", False, reason), m
        assert r["fail_time"] == pytest.approx(t, abs=1e-6), m
        assert _paper.failure_text(r) == f"diverged ({reason}) at {t:g} s"
        for idx in ("l2_e", "l2_ec", "l2_u"):  # not a result: worse than any finished run
            assert all(v == math.inf for v in r[idx].values()), (m, idx)
        assert r["t_conv_x"] is None and r["t_conv_y"] is None  # undefined for a diverged run
        assert all(0 < v < math.inf for v in r["partial"]["l2_e"].values()), m  # the truncated values, own name
    assert results["mit_sm"]["status"] == "ok" and "partial" not in results["mit_sm"]
    assert results["mit_sm"]["t_conv_y"] is None  # |e_y| > 0.05 m at 5 s


def test_no_claim_is_decided_on_a_diverged_run(gamma_run):
    results, _, claims = gamma_run
    assert len(claims) == 8
    for c in claims:  # every claim names MIT (and MIT-Twisting, MIT-HOSM)
        assert c["holds"] is None and c["status"] == "undecided"
        for m, (reason, t) in DIVERGED.items():
            assert f"{LABEL[m]} diverged ({reason}) at {t:g} s" in c["why"], c


def _rows(md: str, label: str) -> list[list[str]]:
    return [
        [x.strip() for x in line.strip("|").split("|")] for line in md.splitlines() if line.startswith(f"| {label} |")
    ]


def test_tables_md_shows_no_number_of_a_diverged_run_as_a_result(gamma_run):
    results, _, claims = gamma_run
    md = qj.studies.tables_markdown(results, claims)
    tables, note = md.split("## Diverged runs")
    for m, (reason, t) in DIVERGED.items():
        rows = _rows(tables, LABEL[m])
        assert len(rows) == 5  # three angle tables, the position table and the other indices
        for row in rows:
            assert row[1] == f"diverged ({reason}) at {t:g} s" and row[2] == row[3] == "diverged", row
        assert _rows(tables, LABEL[m])[3][4] == "diverged"  # t_conv y
        partial = f"{results[m]['partial']['l2_e']['pitch']:.4f}"
        assert partial not in tables and partial in note  # shown only in the note, labelled partial
    assert "**partial**" in note
    healthy = _rows(tables, "MIT-SM")[0]
    assert healthy[1] == f"{results['mit_sm']['l2_e']['pitch']:.4f}"
    assert "inf" not in md and "nan" not in md
    assert md.count("| undecided (MIT diverged (gain) at 0.417 s; ") == 8


# --- the commands, end to end -----------------------------------------------------


def _recording(monkeypatch, name: str) -> list:
    """Wrap ``_plots.<name>`` so that the ``Figures`` it returns (with their descriptions) are kept."""
    real, kept = getattr(_plots, name), []
    monkeypatch.setattr(_plots, name, lambda *a, **k: kept.append(real(*a, **k)) or kept[-1])
    return kept


def _figure_info(figs) -> dict:
    return {p.stem: i for p, i in zip(figs, figs.info)}


def _legend(info: dict, axes: int = 0) -> list[str]:
    return [label for label, _, _ in info["axes"][axes]["lines"]]


def test_paper_cli_marks_the_diverged_mechanisms(gamma_run, tmp_path, capsys, monkeypatch):
    out, figs = tmp_path / "paper", _recording(monkeypatch, "plot_paper")
    assert main(["paper", *[a for s in GAMMA for a in ("--set", s)], "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for m, (reason, t) in DIVERGED.items():
        assert re.search(rf"^\[\d/4\] {LABEL[m]} +diverged \({reason}\) at {t:g} s", text, flags=re.M), m
        assert re.search(rf"^{LABEL[m]} +diverged \({reason}\) at {t:g} s", text, flags=re.M), m  # the summary
    assert "0 hold, 0 fail, 8 undecided (of 8)" in text
    assert "[holds]" not in text and "[fails]" not in text and text.count("[undecided]") == 8
    tables = json.loads((out / "tables.json").read_text())
    assert set(tables["diverged"]) == set(DIVERGED)
    for m, (reason, t) in DIVERGED.items():
        d, r = tables["diverged"][m], tables["ours"][m]
        assert (d["fail_reason"], d["fail_time"], d["text"]) == (
            reason,
            pytest.approx(t, abs=1e-6),
            f"diverged ({reason}) at {t:g} s",
        )
        assert r["status"] == "diverged" and r["l2_e"]["pitch"] is None and r["t_conv_x"] is None
        assert r["partial"]["l2_e"]["pitch"] > 0
    assert all(c["holds"] is None and "MIT diverged (gain) at 0.417 s" in c["why"] for c in tables["claims"])
    md = (out / "tables.md").read_text()
    assert (
        "**Diverged: MIT diverged (gain) at 0.417 s; MIT-Twisting diverged (rate) at 3.591 s; "
        "MIT-HOSM diverged (rate) at 1.129 s.**" in md
    )
    info = _figure_info(figs[0])  # the legends, and a dotted line at each fail time
    assert (
        _legend(info["fig04_x"])
        == [
            "MIT (diverged 0.42 s)",
            "MIT-SM",
            "MIT-Twisting (diverged 3.59 s)",
            "MIT-HOSM (diverged 1.13 s)",
            "reference",
        ]
        + ["_diverged"] * 3
    )
    assert "MIT (diverged 0.42 s)" in info["fig11_mit_control"]["suptitle"]
    assert "diverged" not in info["fig15_mit_sm_control"]["suptitle"]
    assert _legend(info["fig11_mit_control"]).count("_diverged") == 1


def test_simulate_states_the_failure_and_keeps_the_partial_values_apart(tmp_path, capsys, monkeypatch):
    out, figs = tmp_path / "run", _recording(monkeypatch, "plot_run")
    assert main(["simulate", "--mechanism", "mit", *[a for s in GAMMA for a in ("--set", s)], "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "status DIVERGED (gain) at 0.417 s: the run did not finish" in text
    assert re.search(r"^  partial, over \[t0, 0\.417 s\) only: L2\[e\] deg", text, flags=re.M)
    m = json.loads((out / "metrics.json").read_text())
    assert list(m)[:4] == ["status", "ok", "fail_time", "fail_reason"]  # first, where they are seen
    assert (m["status"], m["ok"], m["fail_reason"]) == ("diverged", False, "gain")
    assert m["fail_time"] == pytest.approx(0.417, abs=1e-6)
    assert all(v is None for v in m["l2_e"].values()) and m["pos_rms_total"] is None
    assert m["partial"]["l2_e"]["pitch"] == pytest.approx(2.97, abs=0.005)  # the "2.97 deg", labelled
    tracking = _figure_info(figs[0])["tracking"]
    assert tracking["suptitle"] == "MIT (diverged 0.42 s) position tracking"
    assert _legend(tracking) == ["flown (diverged 0.42 s)", "reference", "_diverged"]


def test_full_model_convergence_never_is_never(tmp_path):
    """``paper --model full --set sim.duration=4``: |e_y| > 0.05 m at the end for every
    mechanism; t_conv y is never (not 3.99 s) and the y claim is not decided on a tie."""
    results, logs = qj.run_paper(qj.config.load_paper_configs(None, ['model="full"', "sim.duration=4"], preset="paper"))
    for m, log in logs.items():
        err = np.abs(np.asarray(log.position_desired) - np.asarray(log.position))
        t = np.asarray(log.time)
        for i, axis in enumerate("xy"):
            tc = results[m][f"t_conv_{axis}"]
            if err[-1, i] > CONVERGENCE_TOL:
                assert tc is None, (m, axis)
            else:  # converged within the horizon: within tol from tc on
                assert tc is not None and tc < t[-1] and np.all(err[t >= tc, i] <= CONVERGENCE_TOL), (m, axis)
    assert all(results[m]["t_conv_y"] is None for m in results)  # the observation
    claims = {c["id"]: c for c in qj.studies.ordering_claims(results)}
    assert claims["hosm_fastest_y"]["holds"] is None
    assert claims["hosm_fastest_y"]["why"] == "no mechanism converges within the horizon"
    tx = {m: results[m]["t_conv_x"] for m in results}
    others = [v for m, v in tx.items() if m != "mit_hosm"]
    if (
        tx["mit_hosm"] is not None
        and tx["mit_hosm"] in others
        and all(o is None or o >= tx["mit_hosm"] for o in others)
    ):
        assert claims["hosm_fastest_x"]["holds"] is None  # a tie decides nothing
    md = qj.studies.tables_markdown(results, list(claims.values()))
    assert all(_rows(md, LABEL[m])[3][4] == "never" for m in results) and "3.99" not in md
