"""The paper's eight claims (``_paper.CLAIMS`` and "MIT-HOSM converges fastest" in x and in
y, Espinoza-Fraire et al. 2021, Tables 1–3) re-expressed through ``compare``: an ordering
of single numbers becomes a chain of paired comparisons over seeds.

A claim "A > B > C > D" on a metric (e.g. ``l2_e_pitch``) reads, for each consecutive pair
of its order, the compare row of the two arms named by the mechanisms (``mit``,
``mit_sm``, ``mit_twisting``, ``mit_hosm``) on that metric:

* the pair is **as claimed** when the row has a verdict (interval of the mean difference
  excludes zero and the sign-flip ``p <= 1 - confidence``) and the earlier mechanism of the
  order has the larger values;
* **opposite** when it has a verdict the other way;
* **no difference** when it has none; **not compared** when runs diverged (the row has
  no result) or the arm or metric is not in the study.

The claim **holds** when every pair is as claimed, **fails** when some pair is opposite,
and is **undecided** otherwise (``why`` names the pairs with no difference or not
compared).

"MIT-HOSM converges fastest" in x (in y) reads the rows of MIT-HOSM against each other
mechanism on ``t_conv_x`` (``core._metrics.ConvergenceTime``: smaller is faster).  A seed
that did not converge within the horizon (``converged_x`` 0) reads the horizon, a lower
bound of its true time, which can only shrink a difference in which that arm is the slower
one: a verdict is therefore kept only in the direction the censoring cannot have made (MIT-HOSM
faster when none of its seeds is censored, the rival faster when none of the rival's is),
and the pair is "not compared" otherwise.  A study without ``t_conv_x`` in its metrics leaves
the claims undecided (``NO_CONVERGENCE``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core._registry import label_of
from ._paper import CLAIMS, CONVERGENCE_TOL, FASTEST, PAPER_MECHANISMS, _claim, claim_counts, claim_verdict

__all__ = [
    "paper_claims",
    "every_paper_claim",
    "paper_claims_markdown",
    "has_paper_arms",
    "claim_metric",
    "NO_CONVERGENCE",
]

#: Why the convergence claims are undecided through compare when the study has no
#: convergence time among its metrics.
NO_CONVERGENCE = "no convergence-time metric in the compare metric set"


def claim_metric(axis: str, index: str) -> str:
    """The compare metric column of a claim: ``l2_e`` on ``pitch`` is ``l2_e_pitch``."""
    return f"{index}_{axis}"


def has_paper_arms(result) -> bool:
    """Whether the study has an arm named after each of the paper's four mechanisms (an
    arm named so that sets another ``mechanism`` makes its pairs "not compared")."""
    return all(m in result.arms for m in PAPER_MECHANISMS)


def _row(result, scenario: str, x: str, y: str, metric: str, vehicle: str | None):
    """The compare row of the pair ``{x, y}`` (either order) or None."""
    for c in result.comparisons:
        if (c.vehicle, c.scenario, c.metric) == (vehicle, scenario, metric) and {c.a, c.b} == {x, y}:
            return c
    return None


def _pair(result, scenario: str, hi: str, lo: str, metric: str, vehicle: str | None) -> dict[str, Any]:
    """One consecutive pair of a claim's order: ``hi`` is claimed to have the larger values."""
    out: dict[str, Any] = dict(larger=hi, smaller=lo, metric=metric)
    missing = [m for m in (hi, lo) if m not in result.arms]
    if missing:
        return dict(out, outcome="not compared", detail=f"no arm {', '.join(missing)} in the study")
    other = [
        m for m in (hi, lo) if isinstance(result.arms[m].get("mechanism"), str) and result.arms[m]["mechanism"] != m
    ]
    if other:  # an arm named after a mechanism that sets another one: not that mechanism's arm
        names = ", ".join(f"arm {m} sets mechanism {result.arms[m]['mechanism']}" for m in other)
        return dict(out, outcome="not compared", detail=names)
    if metric not in result.metrics:
        return dict(out, outcome="not compared", detail=f"metric {metric} not compared in the study")
    c = _row(result, scenario, hi, lo, metric, vehicle)
    if c is None:
        return dict(out, outcome="not compared", detail=f"no compare row for {hi}, {lo} on {metric}")
    out.update(a=c.a, b=c.b, verdict=c.verdict)
    r = c.result
    if r is None:
        return dict(out, outcome="not compared", detail=c.verdict)
    out.update(mean_b_minus_a=r.mean, low=r.low, high=r.high, p=r.p, n=r.n)
    if r.verdict == "no difference":
        return dict(out, outcome="no difference", detail=c.verdict)
    # a verdict: the interval of mean(b - a) excludes zero; its sign says which arm is larger
    larger = c.b if r.low > 0 else c.a
    return dict(out, outcome="as claimed" if larger == hi else "opposite", detail=c.verdict)


def _pair_text(p: dict) -> str:
    head = f"{label_of(p['larger'])} > {label_of(p['smaller'])}"
    if "mean_b_minus_a" in p:
        diff = p["mean_b_minus_a"] if p["b"] == p["larger"] else -p["mean_b_minus_a"]
        span = sorted(x if p["b"] == p["larger"] else -x for x in (p["low"], p["high"]))
        tail = f"; {p['detail']}" if p["outcome"] == "not compared" else ""
        return f"{head}: {p['outcome']} (Δ {diff:.4g} [{span[0]:.4g}, {span[1]:.4g}], p {p['p']:.3g}{tail})"
    return f"{head}: {p['outcome']} ({p['detail']})"


def _ordering(result, scenario, vehicle, cid, text, axis, index, order) -> dict:
    metric = claim_metric(axis, index)
    pairs = [_pair(result, scenario, hi, lo, metric, vehicle) for hi, lo in zip(order, order[1:])]
    return _chain(cid, text, pairs, metric, scenario, vehicle)


def _chain(cid, text, pairs, metric, scenario, vehicle) -> dict:
    """The claim record of a chain of pairs: holds when every pair is as claimed, fails when
    some pair is opposite, undecided otherwise (``why``: the pairs with no verdict)."""
    outcomes = [p["outcome"] for p in pairs]
    holds: bool | None = None
    if all(o == "as claimed" for o in outcomes):
        holds = True
    elif "opposite" in outcomes:
        holds = False
    why = "; ".join(_pair_text(p) for p in pairs if p["outcome"] in ("no difference", "not compared"))
    ours = "; ".join(_pair_text(p) for p in pairs)
    rec = _claim(cid, text, holds, ours, "" if holds is not None else why)
    return dict(rec, metric=metric, scenario=scenario, vehicle=vehicle, pairs=pairs)


def _censored(result, scenario: str, vehicle: str | None, arm: str, axis: str) -> int | None:
    """How many of ``arm``'s seeds did not converge in ``axis`` within the horizon
    (``converged_<axis>`` 0 in its stored runs; a diverged seed does not count: its pair is
    compared only on ``stable``), or None when its runs do not say."""
    key = (scenario, arm) if vehicle is None else (vehicle, scenario, arm)
    runs = result.runs.get(key)
    try:
        conv = np.asarray(runs.column(f"converged_{axis}"), dtype=np.float64)
        ok = np.asarray(runs.column("status")) == "ok"
    except (AttributeError, KeyError, ValueError):
        return None
    return int(np.sum(ok & (conv < 0.5)))


def _fastest(result, scenario, vehicle, axis: str) -> dict:
    text = f"{label_of(FASTEST)} converges fastest in {axis} (|e_{axis}| < {CONVERGENCE_TOL} m)"
    cid = f"hosm_fastest_{axis}"
    metric = f"t_conv_{axis}"
    if metric not in result.metrics:
        rec = _claim(cid, text, None, "—", NO_CONVERGENCE)
        return dict(rec, metric=None, scenario=scenario, vehicle=vehicle, pairs=[])
    rivals = [m for m in PAPER_MECHANISMS if m != FASTEST]
    pairs = []
    for rival in rivals:  # claimed: the rival's time is the larger
        p = _pair(result, scenario, rival, FASTEST, metric, vehicle)
        if p["outcome"] in ("as claimed", "opposite"):
            faster = {"as claimed": FASTEST, "opposite": rival}[p["outcome"]]  # must not be censored
            k = _censored(result, scenario, vehicle, faster, axis)
            if k is None or k > 0:
                said = "its runs do not say" if k is None else f"{k} of {p['n']} seeds did not converge"
                p = dict(
                    p,
                    outcome="not compared",
                    detail=f"{label_of(faster)}: {said} in {axis} within the horizon (censored)",
                )
        pairs.append(p)
    return _chain(cid, text, pairs, metric, scenario, vehicle)


def paper_claims(result, scenario: str | None = None, vehicle: str | None = None) -> list[dict]:
    """The paper's eight claims in ``scenario`` (default: the study's only scenario) on
    ``vehicle`` (required when the study has vehicles), each a ``_paper._claim`` record
    (``id``, ``claim``, ``holds``, ``status``, ``why``, ``ours``) with ``metric``,
    ``scenario``, ``vehicle`` and ``pairs`` (per consecutive pair of the claim's order:
    ``larger``, ``smaller``, ``outcome`` — ``"as claimed"``, ``"opposite"``, ``"no
    difference"``, ``"not compared"`` — the compare row's ``a``, ``b``, ``verdict`` and, when
    compared, ``mean_b_minus_a``, ``low``, ``high``, ``p``, ``n``).  See the module doc."""
    if scenario is None:
        if len(result.scenarios) != 1:
            raise KeyError(f"this study has scenarios {list(result.scenarios)}: give scenario=")
        scenario = result.scenarios[0]
    if scenario not in result.scenarios:
        raise KeyError(f"scenario {scenario!r} is not in the study's {list(result.scenarios)}")
    if vehicle is None and result.vehicles:
        raise KeyError(f"this study compares vehicles {list(result.vehicles)}: give vehicle=")
    if vehicle is not None and vehicle not in result.vehicles:
        raise KeyError(f"vehicle {vehicle!r} is not in the study's {list(result.vehicles)}")
    out = [_ordering(result, scenario, vehicle, *c) for c in CLAIMS]
    return out + [_fastest(result, scenario, vehicle, axis) for axis in ("x", "y")]


def every_paper_claim(result) -> list[dict]:
    """``paper_claims`` for every (vehicle, scenario) of the study, in order."""
    return [c for v in (result.vehicles or (None,)) for sc in result.scenarios for c in paper_claims(result, sc, v)]


def paper_claims_markdown(result, claims: Sequence[dict] | None = None) -> str:
    """``claims.md``: per (vehicle,) scenario the count line and one row per claim."""
    claims = every_paper_claim(result) if claims is None else list(claims)
    pct = f"{100 * result.confidence:g} %"
    lines = [
        "# The paper's claims through compare",
        "",
        f"Config hash `{result.config_hash}`; {len(result.seeds)} seeds per arm; {pct} intervals.",
        "",
        "Each claim is a chain of paired comparisons: for each consecutive pair of its order, the",
        "compare row of the two mechanisms on the claim's metric. A claim holds when every pair has",
        "the verdict its order predicts, fails when some pair has the opposite verdict, and is",
        "undecided otherwise (docs/compare.md, *The paper's claims through compare*).",
        "",
    ]
    groups: dict[tuple, list[dict]] = {}
    for c in claims:
        groups.setdefault((c["vehicle"], c["scenario"]), []).append(c)
    for (vehicle, scenario), rows in groups.items():
        lines += [f"## {scenario if vehicle is None else f'{vehicle}, {scenario}'}", "", claim_counts(rows), ""]
        lines += ["| claim | metric | holds | pairs |", "|---|---|---|---|"]
        for c in rows:
            cells = (c["claim"], c["metric"] or "—", claim_verdict(c), c["ours"])
            lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in cells) + " |")
        lines.append("")
    return "\n".join(lines)
