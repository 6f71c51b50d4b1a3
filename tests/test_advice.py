"""Settings that cannot act in a run are said, once, as a QuadjaxInertSettingWarning; and
the warnings are true: each "inert" setting is checked to change nothing in the run."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import quadjax as qj
from quadjax.config import QuadjaxInertSettingWarning, advice, disturbance_text, warn_inert
from quadjax.config._advice import default_index, index_advice
from quadjax.studies import default_perturbations
from quadjax.studies._tune import perturbed_plants

Warn = QuadjaxInertSettingWarning
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _short(cfg, duration=0.2):
    return cfg.set("sim.duration", duration)


# ------------------------------------------------------------------- disturbances


def test_gust_after_the_end_warns_and_really_does_nothing():
    cfg = _short(qj.paper("mit"), 0.5).set("disturbance", "gust")  # default start 10 s > 0.5 s
    with pytest.warns(Warn, match=r"gust starts at 10 s, at or after the end of the 0.5 s run"):
        msgs = warn_inert(cfg)
    assert len(msgs) == 1
    assert disturbance_text(cfg).startswith("gust never acts")
    with_gust = qj.simulate(cfg, log=False).metrics
    without = qj.simulate(cfg.set("disturbance", "none"), log=False).metrics
    # the same up to rounding (adding the zero force is exact, but it is another XLA program)
    np.testing.assert_allclose(np.asarray(with_gust.l2_e), np.asarray(without.l2_e), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(with_gust.pos_rms), np.asarray(without.pos_rms), rtol=1e-13)


def test_disturbance_windows_in_words():
    base = qj.paper()
    assert disturbance_text(base) == "no disturbance"
    assert disturbance_text(base.set("disturbance", "gust")) == "gust acts on [10, 12] s"
    step = base.set("disturbance", "step").set("disturbance.force", [1.0, 0.0, 0.0]).set("disturbance.start", 2.5)
    assert disturbance_text(step) == "step acts from 2.5 s"
    assert advice(step) == []
    assert disturbance_text(base.set("disturbance", "turbulence")) == "turbulence acts throughout"
    # a step after the end, a zero amplitude, a gust entirely before the L2 window
    late = step.set("disturbance.start", 45.0)
    assert any("never acts" in m for m in advice(late))
    zero = base.set("disturbance", "step")  # default force and torque are 0
    assert advice(zero) == ["disturbance: step has zero amplitude: it does nothing"]
    early = base.set("disturbance", "gust").set("sim.t0", 20.0)
    assert any("before the L2 window [20, 40] s" in m for m in advice(early))
    # sweeping the disturbance's own numbers: no claim about a window
    assert advice(late, swept_keys=["disturbance.start"]) == []


# ------------------------------------------------------------------- vehicle fields


def test_fields_the_reduced_model_does_not_read():
    cfg = qj.paper()
    unread = ["plant.iw", "plant.k_rd", "plant.thrust_to_weight", "plant.tau_m"]
    msgs = advice(cfg, perturbed_keys=unread)
    for k in unread:
        assert any(
            m.startswith(f"{k}: the reduced model does not read") and "read by the full model" in m for m in msgs
        ), k
    assert advice(cfg.with_model("full"), perturbed_keys=unread + ["plant.mass"]) == []
    # a plant value that differs from the nominal one, not swept: said as well
    assert advice(cfg.set("plant.tau_m", 0.02)) == [
        "plant.tau_m: the reduced model does not read tau_m (read by the full model): setting it changes nothing"
    ]
    # the controller reads the nominal inertia: no advice for quad.ix
    assert advice(cfg, swept_keys=["quad.ix", "plant.c1"]) == []


def test_mass_on_the_reduced_model_without_force_perturbs_nothing():
    cfg = _short(qj.paper("mit"))
    pm = qj.studies.parse_perturbation("mass=±20%")
    with pytest.warns(Warn, match=r"plant.mass: the reduced model uses mass only .* perturbing it changes nothing"):
        rep = qj.robustness(cfg, [pm], 8, mechanisms=("mit",), progress=False)
    assert len(set(rep.result.column("mass" if "mass" in rep.result.columns else "plant.mass").tolist())) == 8
    for col in ("l2_e_roll", "l2_e_pitch", "pos_rms_total"):  # the warning is true: every sample is the same run
        assert len(set(rep.result.column(col).tolist())) == 1, col
    assert any(m.startswith("plant.mass") for m in rep.advice)
    text = qj.studies.report_markdown(rep, [pm])
    assert "## Advice" in text and "plant.mass" in text and "Disturbance: no disturbance." in text
    # with a horizontal force the mass acts: no warning
    forced = cfg.set("disturbance", "constant").set("disturbance.force", [0.5, 0.0, 0.0])
    assert advice(forced, perturbed_keys=["plant.mass"]) == []


def test_report_says_when_the_gust_acts():
    cfg = (
        _short(qj.paper("mit"))
        .set("disturbance", "gust")
        .set("disturbance.start", 0.05)
        .set("disturbance.duration", 0.1)
    )
    rep = qj.robustness(cfg, [qj.studies.parse_perturbation("ix=±30%")], 2, mechanisms=("mit",), progress=False)
    assert rep.disturbance == "gust acts on [0.05, 0.15] s"
    assert "Disturbance: gust acts on [0.05, 0.15] s." in qj.studies.report_markdown(rep, [])
    assert rep.advice == []


# ------------------------------------------------------------------ mechanisms


def test_mit_ignores_k_theta_and_the_sweep_says_so():
    cfg = _short(qj.paper("mit"), 1.0)  # long enough for sign σ to differ with kΘ (MIT-SM)
    spec = qj.SweepSpec((qj.SweepParam("adapt.k_theta", values=(0.5, 2.0, 8.0)),), mechanisms=("mit", "mit_sm"))
    with pytest.warns(Warn, match=r"adapt.k_theta: MIT ignores it .*sweeping it costs compute for nothing") as rec:
        res = qj.sweep(cfg, spec, progress=False)
    assert sum(issubclass(w.category, Warn) for w in rec) == 1  # MIT only, once
    mech = np.asarray([r[0] for r in res.rows])
    mit, sm = res.column("l2_e_pitch")[mech == "mit"], res.column("l2_e_pitch")[mech == "mit_sm"]
    assert len(set(mit.tolist())) == 1 and len(set(sm.tolist())) == 3  # true for MIT, and MIT-SM does use it


def test_twisting_forms_and_differentiators():
    classic = qj.paper("mit_twisting").set("mechanism.form", "classic")
    msgs = advice(
        classic,
        tuned_keys=["mechanism.beta_x", "mechanism.alpha_x", "mechanism.s_x", "mechanism.r1", "mechanism.diff.lambda0"],
    )
    assert [m.split(":")[0] for m in msgs] == ["mechanism.alpha_x", "mechanism.beta_x", "mechanism.s_x"]
    assert all("classic form" in m and "zero gradient" in m for m in msgs)
    paper_form = advice(qj.paper("mit_twisting"), swept_keys=["mechanism.r1", "mechanism.r2[1]", "mechanism.beta_x"])
    assert [m.split(":")[0] for m in paper_form] == ["mechanism.r1", "mechanism.r2[1]"]
    hosm = ["mechanism.diff.lambda0", "mechanism.diff.lambda2", "mechanism.alpha_p", "adapt.k_theta"]
    assert advice(qj.paper("mit_hosm"), swept_keys=hosm) == []


def test_tune_records_its_advice():
    cfg = _short(qj.paper("mit"), 0.1)
    with pytest.warns(Warn, match="adapt.k_theta: MIT ignores it"):
        res = qj.tune(cfg, ["k_theta", "gamma"], steps=2, progress=False)
    assert res.advice and res.advice[0].startswith("adapt.k_theta")
    i = res.keys.index("adapt.k_theta")  # the warning is true: its gradient is zero, Adam never moves it
    k = [step[0][i] for step in res.history["values"]]
    assert k[0] == k[1] == pytest.approx(res.initial_values["adapt.k_theta"], rel=1e-12)


# ------------------------------------------------------------------ sweep index


def test_reference_sweeps_are_not_ranked_by_l2_e():
    assert default_index(["mechanism.alpha_p"]) == "l2_e_pitch"
    assert default_index(["mechanism.alpha_p", "reference.omega_n"]) == "pos_rms_total"
    (msg,) = index_advice(["reference.omega_n"], "l2_e_pitch")
    assert "degenerate" in msg and "l2_ec_pitch" in msg and "pos_rms_total" in msg
    assert index_advice(["reference.omega_n"], "l2_ec_pitch") == [] == index_advice(["mechanism.alpha_p"], "l2_e_pitch")
    _, spec = qj.studies.load_sweep_spec(EXAMPLES / "sweep_small.toml")
    keys = [p.key for p in spec.params]
    assert "reference.omega_n" in keys and index_advice(keys, default_index(keys)) == []


# ------------------------------------------------------------------ robust defaults


def test_default_perturbations_follow_what_the_model_reads():
    red = [p.key for p in default_perturbations(qj.paper())]
    full = [p.key for p in default_perturbations(qj.paper().with_model("full"))]
    assert "plant.mass" not in red and "plant.mass" in full
    assert {"plant.ix", "plant.iy", "plant.iz", "plant.arm", "plant.b", "plant.d", "plant.c1"} <= set(red)
    assert advice(qj.paper(), perturbed_keys=red) == []
    rb = qj.studies.Robust(samples=6)
    q_red, q_full = perturbed_plants(qj.paper(), rb), perturbed_plants(qj.paper().with_model("full"), rb)
    assert np.all(np.asarray(q_red.mass) == 1.0) and len(set(np.asarray(q_full.mass).tolist())) == 6
    for f in ("ix", "arm", "b", "d", "c1"):  # the same draws on both models
        assert len(set(np.asarray(getattr(q_red, f)).tolist())) == 6
        np.testing.assert_array_equal(np.asarray(getattr(q_red, f)), np.asarray(getattr(q_full, f)))


def test_warnings_are_silent_when_nothing_is_inert():
    with warnings.catch_warnings():
        warnings.simplefilter("error", Warn)
        assert warn_inert(qj.paper(), swept_keys=["mechanism.alpha_p", "reference.zeta"]) == []


# ------------------------------------------------------------------ command line


def test_cli_prints_each_advice_once_and_records_it(tmp_path, capsys):
    from quadjax.cli._cli import main  # the command line has no public Python entry besides main

    spec = tmp_path / "spec.toml"
    spec.write_text(
        'preset = "paper"\nmechanisms = ["mit"]\n[set]\n"sim.duration" = 0.2\n'
        '[params."reference.omega_n"]\nvalues = [4.0, 6.0]\n[params."adapt.k_theta"]\nvalues = [1.0, 3.0]\n'
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--format", "png"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("quadjax: warning: ")]
    assert sum("adapt.k_theta: MIT ignores it" in ln for ln in lines) == 1, err
    best = (out / "best.md").read_text()
    assert best.startswith("# Best members by pos_rms_total") and "## Advice" in best and "adapt.k_theta" in best

    rob = tmp_path / "rob"
    argv = [
        "robustness",
        "--mechanisms",
        "mit",
        "--samples",
        "2",
        "--set",
        "sim.duration=0.2",
        "--disturbance",
        "gust",
        "--out",
        str(rob),
        "--quiet",
    ]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert sum("gust starts at 10 s" in ln for ln in err.splitlines() if ln.startswith("quadjax: warning: ")) == 1, err
    rep = json.loads((rob / "report.json").read_text())
    assert rep["disturbance"].startswith("gust never acts") and any("gust starts at 10 s" in a for a in rep["advice"])
    assert "plant.mass=±20%" not in rep["perturbations"] and "plant.ix=±30%" in rep["perturbations"]  # the defaults
    assert "Disturbance: gust never acts" in (rob / "report.md").read_text()
