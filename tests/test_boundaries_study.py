"""``quadjax.studies.boundaries`` and ``quadjax boundaries``: every (vehicle, arm) row is a
bisection of that arm's config (checked by plain runs at its bracket's ends), a rerun with
the journal reads the finished rows instead of computing them (and recomputes when the
search changes or the journal is damaged), a range without a boundary is said, never given
a number, and bad input is one error before anything compiles."""

from __future__ import annotations

import json

import numpy as np
import pytest

import quadjax as qj
from quadjax.cli import main
from quadjax.core._errors import ConfigError
from quadjax.studies import boundaries
from quadjax.studies._boundaries import load_boundary_spec

BASE = qj.paper().with_vehicle("crazyflie2").set("model", "full").set("sim.duration", 2.0)
ARMS = {"mit": {"mechanism": "mit"}, "hosm": {"mechanism": "mit_hosm"}}
KW = dict(key="latency.delay", low=0.0, high=0.3, tol=0.02, confirm=3, progress=False)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    journal = tmp_path_factory.mktemp("b") / "journal.json"
    return boundaries(BASE, ARMS, journal=journal, **KW), journal


def _ok(cfg) -> bool:
    return bool(qj.simulate(cfg, log=False).metrics.ok)


def test_each_row_brackets_its_arms_boundary(study):
    res, _ = study
    assert [r.arm for r in res.rows] == list(ARMS) and res.vehicles == ()
    for r in res.rows:
        b = r.boundary
        assert b.found and b.bracket[1] - b.bracket[0] < KW["tol"]
        cfg = qj.set_many(BASE, ARMS[r.arm])
        lo, hi = b.bracket
        assert _ok(cfg.set("latency.delay", lo)) and not _ok(cfg.set("latency.delay", hi))
    assert res.get("mit") is res.rows[0].boundary
    md = res.markdown()
    assert res.study_hash in md and md.count("\n| mit") == 1 and md.count("\n| hosm") == 1


def test_a_rerun_reads_the_journal_and_a_changed_search_does_not(study, tmp_path):
    res, journal = study
    again = boundaries(BASE, ARMS, journal=journal, **KW)
    assert all(r.resumed for r in again.rows) and again.study_hash == res.study_hash
    for a, b in zip(res.rows, again.rows, strict=True):
        assert a.boundary.bracket == b.boundary.bracket and a.boundary.probes == b.boundary.probes
        np.testing.assert_array_equal(a.boundary.confirm_success, b.boundary.confirm_success)
    # one arm changed: only its row is computed again
    other = dict(ARMS, hosm={"mechanism": "mit_hosm", "adapt.gamma_p": 0.0})
    mixed = boundaries(BASE, other, journal=journal, **KW)
    assert [r.resumed for r in mixed.rows] == [True, False] and mixed.study_hash != res.study_hash
    # a damaged journal is recomputed, never trusted
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert not any(r.resumed for r in boundaries(BASE, {"mit": ARMS["mit"]}, journal=bad, **KW).rows)


def test_a_range_without_a_boundary_is_said_not_numbered():
    res = boundaries(BASE, {"mit": {}}, key="latency.delay", low=0.0, high=0.002, confirm=3, progress=False)
    row = res.rows[0]
    assert not row.boundary.found and np.isnan(row.boundary.value)
    assert row.outcome() == "no failure up to high"
    assert "> 0.002" in res.markdown() and "no failure in the range" in res.markdown()


@pytest.mark.parametrize(
    ("arms", "kw", "match"),
    [
        ({"mit": {"mechanism": "nope"}}, {}, "arm mit"),
        ({"mit": {"sim.nope": 1.0}}, {}, "arm mit"),
        ({}, {}, "arms"),
        (ARMS, {"key": "latency.nope"}, "latency.nope"),
        (ARMS, {"low": 0.5}, "low < high"),
        (ARMS, {"vehicles": ["nope"]}, "vehicles"),
        (ARMS, {"confirm": 2}, "confirm"),
        (ARMS, {"tol": 0.0}, "tol"),
        ({"mit": {"latency.delay": 0.01}}, {}, "an arm cannot set it"),
        ({"mit": {"plant.thrust_to_weight": 0.5}}, {}, "arm mit"),  # validate: cannot hover
    ],
)
def test_bad_input_is_one_error_before_anything_runs(arms, kw, match, monkeypatch):
    from quadjax.studies import _boundaries

    def boom(*a, **k):
        raise AssertionError("ran before checking")

    monkeypatch.setattr(_boundaries, "failure_boundary", boom)
    with pytest.raises(ConfigError, match=match):
        boundaries(BASE, arms, **{**KW, **kw})


def test_the_spec_is_checked(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('key = "latency.delay"\nlow = 0.0\nhigh = 0.1\nwhat = 1\n[arms.a]\n')
    with pytest.raises(ConfigError, match="what"):
        load_boundary_spec(p)
    p.write_text("low = 0.0\nhigh = 0.1\n[arms.a]\n")
    with pytest.raises(ConfigError, match="key"):
        load_boundary_spec(p)


def test_the_command_writes_the_table_the_json_and_the_figure(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'preset = "paper"\nvehicles = ["crazyflie2"]\nkey = "latency.delay"\n'
        "low = 0.0\nhigh = 0.3\ntol = 0.02\nconfirm = 3\n"
        '[set]\nmodel = "full"\n"sim.duration" = 2.0\n'
        '[arms.mit]\nmechanism = "mit"\n[arms.hosm]\nmechanism = "mit_hosm"\n'
    )
    out = tmp_path / "out"
    assert main(["boundaries", str(spec), "--out", str(out), "--quiet"]) == 0
    d = json.loads((out / "boundaries.json").read_text(), parse_constant=lambda c: pytest.fail(f"not strict: {c}"))
    assert [r["arm"] for r in d["rows"]] == ["mit", "hosm"] and all(r["outcome"] == "boundary" for r in d["rows"])
    fig = out / d["figures"][0]
    assert fig.is_file() and d["study_hash"][:16] in fig.name
    assert (out / "boundaries.md").read_text().count("\n| ") == 3
    assert not (tmp_path / ".out.boundaries-journal.json").exists()  # removed once complete
    # quadjax rerun runs it again from its own files to the same rows (the journal is gone)
    out2 = tmp_path / "out2"
    assert main(["rerun", str(out), "--out", str(out2)]) == 0
    d2 = json.loads((out2 / "boundaries.json").read_text())
    assert [r["boundary"]["bracket"] for r in d2["rows"]] == [r["boundary"]["bracket"] for r in d["rows"]]
    assert "2 rows: 2 with a boundary" in capsys.readouterr().out
