"""The claim search's per-axis margins (``notebooks/claimsearch.py``: ``axis_gaps`` / ``best_axis``)
when a batched convergence time is ``inf`` (the run never settles within the horizon).

A never-settling run's time counts as the horizon's last sample (``t_end``, its lower
bound): it loses to a run that settles, by a finite margin, and two never-settling runs
tie (the strict claim does not hold).  ``inf - inf`` must not give NaN margins: a NaN
wins ``np.argmax`` and made ``best_axis`` drop every convergence claim of an axis as soon
as one member triple had two never-settling runs (notebook 03's screen then found no
candidate with 7 claims)."""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "notebooks"))  # notebook 03's own helper
import claimsearch as cs  # noqa: E402  (notebooks/claimsearch.py)

INF = math.inf
T_END = 5.0  # [s], the last sample of the (synthetic) horizon


def table(l2, t_conv):
    """One mechanism's batched table (pitch columns only, every member stable)."""
    n = len(t_conv)
    col = lambda v: np.full(n, float(v))  # noqa: E731
    return {
        "ok": np.ones(n, bool),
        "l2_e_pitch": col(l2),
        "l2_u_pitch": col(l2),
        "t_conv_x": np.asarray(t_conv, float),
        "t_end": col(T_END),
    }


def tables(hosm_times):
    """MIT > MIT-SM > MIT-Twisting > MIT-HOSM by 10× in pitch L2[e] and L2[u] (log margin
    ln 10); nobody but MIT-HOSM settles in x (MIT-SM has two members, MIT-Twisting one)."""
    return {
        "mit": table(1000.0, [INF]),
        "mit_sm": table(100.0, [INF, INF]),
        "mit_twisting": table(10.0, [INF]),
        "mit_hosm": table(1.0, hosm_times),
    }


def best(tb):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "invalid value encountered" (inf - inf)
        return cs.best_axis(tb, "pitch")


def test_hosm_settling_first_holds_by_the_margin_to_the_horizon():
    # MIT-HOSM member 0 never settles (ties every other: no claim), member 1 settles at
    # 2.5 s: the others are at least at t_end = 5 s, a log margin of ln(5 / 2.5) = ln 2,
    # below the ln 10 of the table claims.
    claims, margin, triple, used = best(tables([INF, 2.5]))
    assert (claims, used) == (3, ("e", "u", "c"))
    assert abs(margin - math.log(2.0)) < 1e-12
    assert triple == (0, 0, 1)
    _, G = cs.axis_gaps(tables([INF, 2.5]), "pitch")
    assert not np.isnan(G["c"]).any()
    assert (G["c"][:, :, 0] == 0).all()  # never vs never: a tie, not a hold


def test_no_run_settling_is_no_convergence_claim():
    # Nobody settles: the convergence claim holds for no triple; the table claims still do.
    claims, margin, triple, used = best(tables([INF, INF]))
    assert (claims, used) == (2, ("e", "u"))
    assert abs(margin - math.log(10.0)) < 1e-12


def test_hosm_never_settling_loses_to_a_run_that_settles():
    tb = tables([INF])
    tb["mit_twisting"]["t_conv_x"] = np.array([3.0])
    _, G = cs.axis_gaps(tb, "pitch")
    assert abs(G["c"][0, 0, 0] - math.log(3.0 / T_END)) < 1e-12  # < 0: fails
    assert best(tb)[3] == ("e", "u")


def test_an_undefined_margin_does_not_hide_the_triples_that_hold():
    # MIT-SM and MIT-HOSM member 0 settle at t = 0 (never out of the tolerance): for that
    # pair ln 0 - ln 0 is undefined (a tie: no claim).  MIT-HOSM 0 still settles strictly
    # first against MIT-SM 1 (never), so (1, 0, 0) holds all three pitch claims, with the
    # table claims' margin ln 10 (the convergence margin ln 5 - ln 0 is infinite).
    tb = tables([0.0, 2.5])
    tb["mit_sm"]["t_conv_x"] = np.array([0.0, INF])
    with np.errstate(divide="ignore", invalid="ignore"):
        claims, margin, triple, used = cs.best_axis(tb, "pitch")
    assert (claims, used, triple) == (3, ("e", "u", "c"), (1, 0, 0))
    assert abs(margin - math.log(10.0)) < 1e-12


@pytest.mark.parametrize(
    "err, expect",
    [
        ([0.2, 0.1, 0.01, 0.0, 0.0], 0.2),  # last out at t = 0.1: converged from the next sample
        ([0.01, 0.0, 0.02, 0.0, 0.01], 0.0),  # never out
        ([0.2, 0.1, 0.01, 0.0, 0.3], None),  # out at the last sample: never settles
        ([0.2, 0.1, 0.01, 0.0, float("nan")], None),
    ],
)
def test_the_batched_convergence_time_agrees_and_never_is_not_the_horizon(err, expect):
    """claimsearch's JAX screen says inf where qj.studies.convergence_time says never (None), never
    the horizon; otherwise the same time."""
    t = np.arange(5) * 0.1
    ref = qj.studies.convergence_time(t, np.asarray(err))
    ours = float(cs.convergence_time_jax(jnp.asarray(t), jnp.asarray(err), 0.05))
    assert ref == (None if expect is None else pytest.approx(expect))
    assert ours == (math.inf if expect is None else pytest.approx(expect))
