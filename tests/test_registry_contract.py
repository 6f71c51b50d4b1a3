"""The registry contract: every registered mechanism, plant model and integrator passes the
same battery, on a short horizon.

* jit ≡ no-jit, vmap over gains ≡ a Python loop, float32 ≈ float64;
* exact-mode gradients finite w.r.t. the adaptation rate, ωn and every leaf of the
  mechanism; smooth-mode gradients equal central finite differences;
* a TOML round trip reproduces the run bit for bit;
* the paper's tables get a row for it, with the numbers of the run, and the paper's
  figures a curve per mechanism.

The variants are read from ``qj.FAMILIES`` at collection: a newly registered variant is
tested without editing this file.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj

DURATION = 0.6  # N = 600 steps: whole checkpoint segments in float64 (20) and float32 (40)
VARIANTS = [(family, name) for family in ("mechanism", "model", "integrator") for name in qj.FAMILIES[family]]
IDS = [f"{f}={n}" for f, n in VARIANTS]


def _cfg(family: str, name: str) -> qj.Config:
    """The paper preset on the short horizon with ``family`` set to ``name``'s defaults."""
    return qj.set_many(qj.paper(), {family: name, "sim.duration": DURATION, "sim.log_every": 10})


@pytest.fixture(params=VARIANTS, ids=IDS)
def variant(request):
    family, name = request.param
    return family, name, _cfg(family, name)


def _assert_trees_close(a, b, rtol, atol=0.0):
    la, ta = jax.tree_util.tree_flatten_with_path(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    assert ta == tb
    for (path, x), y in zip(la, lb):
        np.testing.assert_allclose(
            np.asarray(x), np.asarray(y), rtol=rtol, atol=atol, err_msg=jax.tree_util.keystr(path)
        )


def _assert_trees_equal(a, b):
    la, ta = jax.tree_util.tree_flatten_with_path(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    assert ta == tb
    for (path, x), y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=jax.tree_util.keystr(path))


def _check_variant(cfg, family, name):
    """The config really runs the variant (not the default by accident)."""
    assert cfg.get(f"{family}.kind") == name
    assert type(getattr(cfg, family)) is qj.FAMILIES[family][name]


# ------------------------------------------------------------------- transforms


EAGER_STEPS = 10  # one logged row (log_every = 10) and the state after it


def test_jit_equals_no_jit(variant):
    """The compiled run vs ``jit=False`` under ``jax.disable_jit`` (every ``lax.scan`` a
    Python loop, every operation on its own) over the first steps: the eager run's logged
    rows and final state against the compiled run's rows at the same steps.  Only
    rounding may differ (XLA fusion and reassociation)."""
    family, name, cfg = variant
    _check_variant(cfg, family, name)
    fast = qj.simulate(cfg, log=True)
    with jax.disable_jit():
        slow = qj.simulate(cfg.set("sim.duration", EAGER_STEPS * cfg.sim.dt), log=True, jit=False)
    rows = EAGER_STEPS // cfg.sim.log_every
    assert slow.log.time.shape == (rows,)
    _assert_trees_close(jax.tree_util.tree_map(lambda x: x[:rows], fast.log), slow.log, rtol=1e-10, atol=1e-13)
    # the eager final state is the state the compiled run logs one row later
    nxt = jax.tree_util.tree_map(lambda x: x[rows], fast.log)
    np.testing.assert_allclose(np.asarray(slow.final.plant.ang), np.asarray(nxt.angles), rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(
        np.asarray(slow.final.reference.theta_mc), np.asarray(nxt.angles_reference), rtol=1e-10, atol=1e-13
    )
    C2 = np.asarray(qj.core.c2(cfg.quad))
    np.testing.assert_allclose(np.asarray(slow.final.adaptive.kappa_p) / C2, np.asarray(nxt.kp), rtol=1e-10)
    assert bool(fast.metrics.ok)
    assert np.all(np.asarray(fast.metrics.l2_e) > 0)
    assert np.any(np.asarray(nxt.kp) != np.asarray(fast.log.kp[0]))  # the gains have adapted by then


GAMMAS = np.array([2e4, 5e4, 1.5e5])
SCALES = np.array([0.5, 1.0, 2.0])


def _gains(cfg, gamma, scale):
    """``cfg`` with ``adapt.gamma_p = gamma`` and its mechanism's first leaf times ``scale``."""
    cfg_g = cfg.set("adapt.gamma_p", gamma)
    own = [k for k in qj.config.leaf_keys(cfg) if k.startswith("mechanism.")]
    return cfg_g.set(own[0], cfg.get(own[0]) * scale) if own else cfg_g


def test_vmap_over_gains_equals_loop(variant):
    """``vmap`` over ``adapt.gamma_p`` and the mechanism's own first gain (set through the
    key paths under tracing) vs one run per pair."""
    family, name, cfg = variant
    batched = jax.vmap(lambda g, s: qj.simulate(_gains(cfg, g, s), log=True).metrics)(
        jnp.asarray(GAMMAS), jnp.asarray(SCALES)
    )
    for i, (g, s) in enumerate(zip(GAMMAS, SCALES)):
        one = qj.simulate(_gains(cfg, float(g), float(s)), log=True).metrics
        _assert_trees_close(jax.tree_util.tree_map(lambda x, i=i: x[i], batched), one, rtol=1e-10, atol=1e-14)
    l2 = np.asarray(batched.l2_e)
    assert np.all(np.abs(np.diff(l2, axis=0)) > 1e-9)  # the gain values really matter


def test_float32_close_to_float64(variant):
    family, name, cfg = variant
    m32 = qj.simulate(cfg, log=True, dtype=jnp.float32).metrics
    m64 = qj.simulate(cfg, log=True, dtype=jnp.float64).metrics
    assert m32.l2_e.dtype == jnp.float32 and m64.l2_e.dtype == jnp.float64
    assert bool(m32.ok) and bool(m64.ok)
    for idx in ("l2_e", "l2_ec", "l2_u"):
        np.testing.assert_allclose(np.asarray(getattr(m32, idx), np.float64), getattr(m64, idx), rtol=1e-3, err_msg=idx)


# -------------------------------------------------------------------- gradients


def _grad_keys(cfg) -> list[str]:
    """A few positive leaves: the adaptation rate, ωn and every leaf of the mechanism."""
    return ["adapt.gamma_p", "reference.omega_n"] + [k for k in qj.config.leaf_keys(cfg) if k.startswith("mechanism.")]


def _cost(cfg, params):
    """A scalar of the indices, as a function of leaves given as ``{key: value}``."""
    m = qj.simulate(qj.set_many(cfg, params), log=False).metrics
    return jnp.sum(m.l2_e) + 0.1 * jnp.sum(m.l2_ec) + m.pos_rms_total


# Module level: one compile per static structure, shared by identical variants.
_value_and_grad = jax.jit(jax.value_and_grad(_cost, argnums=1))


def _params(cfg):
    return {k: jnp.asarray(cfg.get(k), jnp.float64) for k in _grad_keys(cfg)}


def test_exact_mode_gradients_finite(variant):
    family, name, cfg = variant
    assert isinstance(cfg.smoothing, qj.Exact)
    params = _params(cfg)
    mech_keys = [k for k in params if k.startswith("mechanism.")]
    assert len(mech_keys) == len(jax.tree_util.tree_leaves(cfg.mechanism))  # leaf_keys found every leaf
    value, g = _value_and_grad(cfg, params)
    assert np.isfinite(float(value))
    bad = [k for k, v in g.items() if not np.all(np.isfinite(np.asarray(v)))]
    assert not bad, bad
    for k in ("adapt.gamma_p", "reference.omega_n"):
        assert np.any(np.asarray(g[k]) != 0), k


SMOOTH_EPS = 1e-2


def test_smooth_mode_gradients_match_finite_differences(variant, rng):
    """Directional derivative along a random direction in log space (every leaf moves by
    a relative amount) vs central differences at two step sizes (which must agree: the
    difference quotient has converged).  With ε = 1e-2 the smoothed laws still curve
    sharply: the relative truncation error of a log step h is ~1e5 h² (1e-3 at h = 1e-4,
    1e-7 at 1e-6; measured for MIT-HOSM), rounding ~1e-15/h; so h = 2e-6 and 1e-6,
    Richardson-extrapolated (the h² terms cancel; what is left is ~1e-9)."""
    family, name, cfg = variant
    cfg = cfg.set("smoothing", qj.Smooth(eps=SMOOTH_EPS))
    p0 = _params(cfg)
    direction = {
        k: jnp.asarray(rng.choice([-1.0, 1.0], np.shape(v)) * rng.uniform(0.5, 1.0, np.shape(v))) for k, v in p0.items()
    }

    def at(h):
        return {k: p0[k] * jnp.exp(h * direction[k]) for k in p0}

    _, g = _value_and_grad(cfg, p0)
    ad = sum(float(jnp.sum(g[k] * p0[k] * direction[k])) for k in p0)  # chain rule through exp

    def fd(h):
        return (float(_value_and_grad(cfg, at(h))[0]) - float(_value_and_grad(cfg, at(-h))[0])) / (2 * h)

    h = 2e-6
    fd_h, fd_h2 = fd(h), fd(h / 2)
    richardson = (4 * fd_h2 - fd_h) / 3  # cancels the h² term of the central difference
    assert abs(ad) > 1e-6
    assert abs(fd_h2 - richardson) <= 1e-5 * abs(richardson), (fd_h, fd_h2)  # converged
    np.testing.assert_allclose(ad, richardson, rtol=1e-5)


# ----------------------------------------------------------------- config files


def test_toml_round_trip_is_bit_identical(variant, tmp_path):
    family, name, cfg = variant
    path = tmp_path / "config.toml"
    path.write_text(qj.config_to_toml(cfg))
    back = qj.load_config(path)
    _check_variant(back, family, name)
    a, b = qj.simulate(cfg, log=True), qj.simulate(back, log=True)
    _assert_trees_equal(a.metrics, b.metrics)
    _assert_trees_equal(a.log, b.log)


# ------------------------------------------------------------ tables and figures


def _mechanism_of(cfg) -> str:
    return cfg.get("mechanism.kind")


def _label(name: str) -> str:
    return qj.FAMILIES["mechanism"][name].label


def _table_rows(md: str, label: str) -> list[list[str]]:
    """The table rows (cells) whose first cell is ``label``."""
    rows = []
    for line in md.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.strip().startswith("|") and cells and cells[0] == label:
            rows.append(cells)
    return rows


def test_paper_tables_have_a_row(variant):
    family, name, cfg = variant
    mech = _mechanism_of(cfg)
    results, logs = qj.run_paper(cfg, mechanisms=[mech])
    assert list(results) == [mech] and list(logs) == [mech]
    md = qj.studies.tables_markdown(results, qj.studies.ordering_claims(results))
    rows = _table_rows(md, _label(mech))
    assert len(rows) == 5, md  # one per angle table (pitch, roll, yaw), the position table and the other indices
    # the rows show this run's numbers: L2[e] and L2[e_c] per axis as simulated
    m = qj.simulate(cfg, log=True).metrics
    for axis, row in zip((1, 0, 2), rows[:3]):  # the paper's table order: pitch, roll, yaw
        assert row[1] == f"{float(m.l2_e[axis]):.4f}" and row[2] == f"{float(m.l2_ec[axis]):.4f}", row
        paper = qj.studies.PAPER_TABLES[("roll", "pitch", "yaw")[axis]].get(mech)
        assert row[4] == ("—" if paper is None else f"{paper[0]:.4f}"), row


def _color_pixels(png, color: str) -> int:
    """Pixels showing ``color`` over the white background, antialiased or not: the pixel
    is white minus a fraction a > 0.4 of (white − colour) on every channel."""
    import matplotlib.colors
    import matplotlib.image

    img = matplotlib.image.imread(png)[..., :3].astype(np.float64)
    d = 1.0 - np.asarray(matplotlib.colors.to_rgb(color))
    a = np.sum((1.0 - img) * d, axis=-1) / np.sum(d * d)  # least-squares coverage
    resid = np.abs((1.0 - img) - a[..., None] * d).max(axis=-1)
    return int(np.sum((a > 0.4) & (resid < 0.04)))


MECHANISMS = tuple(qj.FAMILIES["mechanism"])


@pytest.fixture(scope="module")
def paper_figures(tmp_path_factory):
    """The paper's figures for every registered mechanism on the short horizon (what is
    plotted depends on the logs' mechanisms only, not on the model or integrator)."""
    cfg = _cfg("mechanism", MECHANISMS[0])
    _, logs = qj.run_paper(cfg, mechanisms=list(MECHANISMS))
    out = tmp_path_factory.mktemp("paper_figures")
    return qj.viz.plot_paper(logs, out)


@pytest.mark.parametrize("mech", MECHANISMS)
def test_paper_figures_have_a_curve(paper_figures, mech):
    paths = list(paper_figures)
    assert paths and all(p.is_file() and p.stat().st_size > 0 for p in paths)
    color = qj.FAMILIES["mechanism"][mech].color
    of = lambda p: p.stem.split("_", 1)[1].rsplit("_", 1)[0]  # noqa: E731  figNN_<mechanism>_<kind>
    own = [p for p in paths if of(p) == mech]
    shared = [p for p in paths if not any(of(p) == m for m in MECHANISMS)]
    assert len(own) >= 4, [p.name for p in paths]  # control, cost, k̂p, k̂d
    assert len(shared) >= 7, [p.name for p in paths]  # Figs 4–10
    missing = [p.name for p in own + shared if _color_pixels(p, color) < 20]
    assert not missing, f"no {color} curve of {mech} in {missing}"
