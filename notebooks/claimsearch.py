"""Searching for settings where the paper's ordering claims hold: the study code of
``03_tuning.ipynb``, a helper next to the notebook (not part of the library; it uses only
quadjax's public API: the top level and the layers' namespaces).

A *candidate* has the layout of ``quadjax.config.PAPER_TUNED``: ``{"common": {key: value}}`` for
what the paper's four mechanisms share, plus ``{mechanism: {key: value}}`` for each
mechanism's own numbers (``mechanism.*`` keys of a config that runs that mechanism).

``ClaimSearch(T, chunk)`` evaluates candidates: ``configs``/``confirm`` (exact mode,
``run_paper`` + ``ordering_claims``: the rule every result is confirmed by), ``evaluate``
(batched metrics and x/y convergence times of many points under ``jax.vmap``),
``joint_run`` (shared settings × own-gain samples), ``robust_search`` and
``perturbation_test``.  The functions ``claims_matrix``, ``axis_gaps``, ``best_axis``,
``rank_settings`` and ``compose`` turn the batched tables into candidates.
"""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from quadjax import SweepParam, SweepSpec, apply_overrides, paper, run_paper, simulate
from quadjax.config import parse
from quadjax.studies import CLAIMS, CONVERGENCE_TOL, PAPER_MECHANISMS, design_points, ordering_claims

__all__ = [
    "ClaimSearch",
    "TOL",
    "MECHS",
    "ROBUST",
    "SHARED",
    "COLS",
    "CLAIM_IDS",
    "with_common",
    "twisting_form",
    "set_own",
    "value_of",
    "own_params",
    "own_keys_of",
    "claims_matrix",
    "axis_gaps",
    "best_axis",
    "split",
    "rank_settings",
    "compose",
    "n_hold",
    "toml_snippet",
    "rounded",
    "preset_snippet",
    "convergence_time_jax",
]

MECHS = PAPER_MECHANISMS  # the paper's four: its claims are about them
ROBUST = MECHS[1:]
AXES = ("roll", "pitch", "yaw")
SHARED = ("adapt.gamma_p", "adapt.gamma_d", "adapt.kp0_scale", "adapt.kd0_scale", "adapt.k_theta")
COLS = ("l2_e_pitch", "l2_u_pitch", "l2_e_roll", "l2_u_roll", "l2_e_yaw", "l2_u_yaw", "t_conv_x", "t_conv_y")
TOL = CONVERGENCE_TOL  # [m], the tolerance of the convergence claims
CLAIM_IDS = [c[0] for c in CLAIMS] + ["hosm_fastest_x", "hosm_fastest_y"]
_JIT: dict = {}


def with_common(ov: dict, extra: dict) -> dict:
    """``ov`` with ``extra`` shared keys."""
    return {**ov, "common": {**ov.get("common", {}), **extra}}


def twisting_form(ov: dict) -> str:
    return ov.get("mit_twisting", {}).get("mechanism.form", "paper")


def set_own(ov: dict, m: str, key: str, value) -> dict:
    """``ov`` with element ``key[i]`` of mechanism ``m``'s own gains set (the other axes kept)."""
    path = parse(key)
    base = ".".join(path.parts)
    own = dict(ov.get(m, {}))
    cur = list(own[base]) if base in own else list(np.asarray(paper(m).get(base), float))
    cur[int(path.index)] = float(value)
    own[base] = cur
    return {**ov, m: own}


def value_of(cfg, key: str) -> float:
    """The number at ``key`` (an element for ``key[i]``; the first axis of a per-axis key)."""
    return float(np.asarray(cfg.get(key), float).flat[0])


def own_params(mech: str, form: str | None = None, lo: float = 1e-5, hi: float = 1.0) -> tuple:
    """The per-axis own gains of a robust mechanism, as log-uniform ``SweepParam``s."""

    def logs(keys, i, lo_=lo, hi_=hi):
        return [SweepParam(f"mechanism.{k}[{i}]", low=lo_, high=hi_, scale="log") for k in keys]

    if mech == "mit_sm":
        return tuple(p for k in ("beta_p", "beta_v") for i in range(3) for p in logs([k], i))
    if mech == "mit_twisting" and form == "classic":
        return tuple(p for i in range(3) for p in logs(["r1", "r2"], i))
    if mech == "mit_twisting":
        return tuple(p for i in range(3) for p in logs(["beta_x", "alpha_x"], i) + logs(["s_x"], i, 1e-3, 10.0))
    if mech == "mit_hosm":
        return tuple(p for k in ("alpha_p", "alpha_v") for i in range(3) for p in logs([k], i))
    return ()


def own_keys_of(ov: dict, mech: str) -> list[str]:
    return [p.key for p in own_params(mech, twisting_form(ov))]


def convergence_time_jax(t, err, tol: float = CONVERGENCE_TOL):
    """``quadjax.studies.convergence_time`` in JAX: the sample after the last ``|err| > tol`` (0 if
    none); ``inf`` when it never settles (the last sample is still out, or NaN), so a run
    that never converges is never "fastest" (``convergence_time`` says ``None``)."""
    n = t.shape[0]
    i = jnp.max(jnp.where(~(jnp.abs(err) <= tol), jnp.arange(n), -1))
    return jnp.where(i < 0, 0.0, jnp.where(i + 1 < n, t[jnp.minimum(i + 1, n - 1)], jnp.inf))


def _batched(keys):
    """The jitted, vmapped metrics of one config with ``keys`` set to each row (cached per keys)."""
    if keys not in _JIT:

        def one(c, row):
            for j, k in enumerate(keys):
                c = c.set(k, row[j])
            r = simulate(c, log=True)
            m, lg = r.metrics, r.log
            err = lg.position_desired - lg.position
            return dict(
                l2_e=m.l2_e,
                l2_u=m.l2_u,
                ok=m.ok,
                tx=convergence_time_jax(lg.time, err[:, 0]),
                ty=convergence_time_jax(lg.time, err[:, 1]),
                t_end=lg.time[-1],
            )

        _JIT[keys] = jax.jit(lambda c, x: jax.vmap(lambda row: one(c, row))(x))
    return _JIT[keys]


def claims_matrix(R: dict) -> np.ndarray:
    """``R[mech][col]``: arrays ``(n_mech, K)``.  Bool ``(NS, NT, NH, K, 8)`` in ``CLAIMS``
    order plus the x, y convergence claims, over every (MIT-SM, Twisting, HOSM) triple."""
    M = {k: v[None] for k, v in R["mit"].items()}
    S = {k: v[:, None, None] for k, v in R["mit_sm"].items()}
    T = {k: v[None, :, None] for k, v in R["mit_twisting"].items()}
    H = {k: v[None, None, :] for k, v in R["mit_hosm"].items()}
    out = []
    for ax in ("pitch", "roll"):
        for c in (f"l2_e_{ax}", f"l2_u_{ax}"):
            out.append((M[c] > S[c]) & (S[c] > T[c]) & (T[c] > H[c]))
    e, u = "l2_e_yaw", "l2_u_yaw"
    out.append((T[e] > H[e]) & (H[e] > M[e]) & (M[e] > S[e]))
    out.append((H[u] > T[u]) & (T[u] > S[u]) & (S[u] > M[u]))
    for c in ("t_conv_x", "t_conv_y"):
        out.append((H[c] < M[c]) & (H[c] < S[c]) & (H[c] < T[c]))
    ok = M["ok"] & S["ok"] & T["ok"] & H["ok"]
    shape = np.broadcast_shapes(*[x.shape for x in out])
    return np.stack([np.broadcast_to(o & ok, shape) for o in out], -1)


def _min(arrays):
    out = arrays[0]
    for a in arrays[1:]:
        out = np.minimum(out, a)
    return out


def _margin_value(tab: dict, col: str) -> np.ndarray:
    """Column ``col`` of ``tab`` as the margins use it: a convergence time that never came
    (``inf``) counts as the horizon's last sample, its lower bound.  So a run that never
    settles still loses to one that does (by a finite margin), and two that never settle
    tie (margin 0: the strict claim does not hold) instead of giving ``inf - inf`` = NaN."""
    v = tab[col]
    return np.minimum(v, tab["t_end"]) if col.startswith("t_conv") else v


def axis_gaps(tb: dict, ax: str):
    """Per-axis log margins (> 0: holds) of each claim on axis ``ax``, over all member
    triples: ``((iS, iT, iH) stable member indices, {claim: margins (S, T, H)})``."""
    L = np.log
    conv = {"pitch": "t_conv_x", "roll": "t_conv_y"}.get(ax)
    cols = [f"l2_e_{ax}", f"l2_u_{ax}"] + ([conv] if conv else [])
    M = {c: _margin_value(tb["mit"], c)[0] for c in cols}
    idx = {m: np.nonzero(tb[m]["ok"])[0] for m in ROBUST}
    V = {m: {c: _margin_value(tb[m], c)[tb[m]["ok"]] for c in cols} for m in ROBUST}
    S, T, H = V["mit_sm"], V["mit_twisting"], V["mit_hosm"]
    s_, t_, h_ = (slice(None), None, None), (None, slice(None), None), (None, None, slice(None))
    lead = lambda x, n, at: np.broadcast_to(x, tuple(n if k == at else 1 for k in range(3)))  # noqa: E731
    G = {}
    if ax != "yaw":
        for name, c in (("e", cols[0]), ("u", cols[1])):
            G[name] = _min(
                [lead(L(M[c]) - L(S[c])[s_], len(S[c]), 0), L(S[c])[s_] - L(T[c])[t_], L(T[c])[t_] - L(H[c])[h_]]
            )
        c = conv
        G["c"] = _min([lead(L(M[c]) - L(H[c])[h_], len(H[c]), 2), L(S[c])[s_] - L(H[c])[h_], L(T[c])[t_] - L(H[c])[h_]])
    else:
        e, u = cols
        G["e"] = _min(
            [
                L(T[e])[t_] - L(H[e])[h_],
                lead(L(H[e])[h_] - L(M[e]), len(H[e]), 2),
                lead(L(M[e]) - L(S[e])[s_], len(S[e]), 0),
            ]
        )
        G["u"] = _min([L(H[u])[h_] - L(T[u])[t_], L(T[u])[t_] - L(S[u])[s_], lead(L(S[u])[s_] - L(M[u]), len(S[u]), 0)])
    return (idx["mit_sm"], idx["mit_twisting"], idx["mit_hosm"]), G


def best_axis(tb: dict, ax: str):
    """``(claims, margin, (iS, iT, iH), claims used)``: the triple making most claims on
    ``ax`` hold, with the widest margin."""
    if not tb["mit"]["ok"][0] or not all(tb[m]["ok"].any() for m in ROBUST):
        return (0, 0.0, None, ())
    (iS, iT, iH), G = axis_gaps(tb, ax)
    names, best = list(G), None
    for k in range(len(names), 0, -1):
        for sub in itertools.combinations(names, k):
            g = _min([G[i] for i in sub])
            g = np.where(np.isnan(g), -np.inf, g)  # undefined (e.g. two runs settled at t = 0: a tie): does not hold
            j = np.unravel_index(np.argmax(g), g.shape)
            if g[j] > 0:
                cand = (k, float(g[j]), (int(iS[j[0]]), int(iT[j[1]]), int(iH[j[2]])), sub)
                if best is None or cand[:2] > best[:2]:
                    best = cand
        if best is not None:
            return best
    return (0, 0.0, None, ())


def split(d: dict, s: int) -> dict:
    """The tables of ``joint_run`` result ``d`` restricted to shared setting ``s``."""
    return {
        m: {k: (v[t["setting"] == s] if isinstance(v, np.ndarray) else v) for k, v in t.items()}
        for m, t in d["tabs"].items()
    }


def rank_settings(d: dict) -> list:
    """Shared settings sorted by achievable claims (per-axis selection), then margin:
    ``[(claims, margin, setting, {axis: best_axis(...)})]``."""
    rows = []
    for s in range(d["S"]):
        tb = split(d, s)
        if not tb["mit"]["ok"][0]:
            continue
        r = {ax: best_axis(tb, ax) for ax in AXES}
        rows.append((sum(v[0] for v in r.values()), min(v[1] for v in r.values()), s, r))
    rows.sort(key=lambda x: (-x[0], -x[1]))
    return rows


def compose(d: dict, s: int, r: dict) -> dict:
    """One candidate: the shared setting ``s`` plus, per axis, the chosen members' own gains."""
    tb = split(d, s)
    ov = with_common(d["base"], {k: float(v) for k, v in zip(d["skeys"], d["SP"][s])})
    for j, m in enumerate(ROBUST):
        for ia, ax in enumerate(AXES):
            if r[ax][2] is None:
                continue
            i = r[ax][2][j]
            for k in tb[m]["keys"][len(d["skeys"]) :]:
                if parse(k).index == ia:
                    ov = set_own(ov, m, k, tb[m][k][i])
    return ov


def n_hold(claims) -> int:
    """How many of ``claims`` hold (an undecided claim, ``holds`` None, does not)."""
    return sum(c["holds"] is True for c in claims)


def toml_snippet(ov: dict, m: str) -> str:
    """A TOML file of mechanism ``m``'s configuration under candidate ``ov``."""
    lines = ['preset = "paper"', f'mechanism.kind = "{m}"']
    for k, v in {**ov.get("common", {}), **ov.get(m, {})}.items():
        if isinstance(v, str):
            lines.append(f'{k} = "{v}"')
        elif isinstance(v, list):
            lines.append(f"{k} = [{', '.join(repr(float(x)) for x in v)}]")
        else:
            lines.append(f"{k} = {float(v)!r}")
    return "\n".join(lines)


def rounded(ov: dict, sig: int = 4) -> dict:
    """``ov`` with every number rounded to ``sig`` significant digits."""
    r = lambda x: float(f"{float(x):.{sig}g}")  # noqa: E731
    one = lambda v: v if isinstance(v, str) else [r(x) for x in v] if isinstance(v, list) else r(v)  # noqa: E731
    return {part: {k: one(v) for k, v in items.items()} for part, items in ov.items()}


def preset_snippet(ov: dict) -> str:
    """``ov`` as Python source, in the layout of ``quadjax.config.PAPER_TUNED``."""
    lines = ["{"]
    for part, items in ov.items():
        lines.append(f"    {part!r}: {{")
        lines += [f"        {k!r}: {v!r}," for k, v in items.items()]
        lines.append("    },")
    return "\n".join(lines + ["}"])


@dataclasses.dataclass
class ClaimSearch:
    """Evaluation of candidates at horizon ``T`` [s]; batches of ``chunk`` points
    (``fixed_chunks``: always pad to whole chunks, so one compiled shape serves every call)."""

    T: float = 40.0
    chunk: int = 512
    fixed_chunks: bool = False

    def mech_cfg(self, ov: dict, m: str, T: float | None = None, extra: dict | None = None):
        """The configuration of mechanism ``m`` under candidate ``ov`` (horizon ``T``, default ``self.T``)."""
        items = {**ov.get("common", {}), **ov.get(m, {}), **(extra or {}), "sim.duration": T or self.T}
        return apply_overrides(paper(m), items)

    def configs(self, ov: dict, T: float | None = None, extra: dict | None = None) -> dict:
        return {m: self.mech_cfg(ov, m, T, extra) for m in MECHS}

    def confirm(self, ov: dict, T: float | None = None, extra: dict | None = None):
        """The rule: exact mode, the full horizon, ``run_paper`` + ``ordering_claims``:
        ``(results, claims, logs)``."""
        res, logs = run_paper(self.configs(ov, T, extra))
        return res, ordering_claims(res), logs

    def evaluate(self, cfg, keys, pts) -> dict:
        """Metrics (``COLS``, ``ok``) of ``cfg`` (one mechanism's config) with ``keys`` set to
        each row of ``pts``; the swept values as columns too."""
        fn, keys = _batched(tuple(keys)), tuple(keys)
        pts = np.asarray(pts, np.float32)
        n, ch = len(pts), self.chunk
        if self.fixed_chunks or n > ch:  # fixed chunks (pad the last); a single smaller batch runs as it is
            pad = np.concatenate([pts, np.repeat(pts[:1], (-n) % ch, 0)])
        else:
            pad, ch = pts, n
        outs = [
            jax.tree_util.tree_map(np.asarray, fn(cfg, jnp.asarray(pad[i : i + ch]))) for i in range(0, len(pad), ch)
        ]
        o = {k: np.concatenate([x[k] for x in outs])[:n] for k in outs[0]}
        res = {
            "ok": o["ok"].astype(bool),
            "t_conv_x": o["tx"].astype(float),
            "t_conv_y": o["ty"].astype(float),
            "t_end": o["t_end"].astype(float),
        }
        for i, a in enumerate(AXES):
            res[f"l2_e_{a}"] = o["l2_e"][:, i].astype(float)
            res[f"l2_u_{a}"] = o["l2_u"][:, i].astype(float)
        for j, k in enumerate(keys):
            res[k] = pts[:, j].astype(float)
        return res

    def joint_run(self, base: dict, skeys, SP, N: int, T: float, seed: int) -> dict:
        """``S`` shared settings (rows of ``SP``) × ``N`` LHS own-gain samples per robust
        mechanism, on top of candidate ``base``."""
        S, tabs = len(SP), {}
        for m in MECHS:
            if m == "mit":
                keys, pts, setting = list(skeys), SP, np.arange(S)
            else:
                op = own_params(m, twisting_form(base))
                OP = design_points(SweepSpec(op, design="lhs", samples=N, seed=seed + 1 + MECHS.index(m)))
                if m == "mit_twisting" and twisting_form(base) == "classic":  # r2 < r1
                    rng = np.random.default_rng(seed + 7)
                    for i in range(3):
                        OP[:, 2 * i + 1] = OP[:, 2 * i] * np.exp(np.log(0.02) * rng.random(N))
                pts = np.concatenate([np.repeat(SP, N, 0), np.tile(OP, (S, 1))], 1)
                keys, setting = list(skeys) + [p.key for p in op], np.arange(S * N) // N
            tabs[m] = self.evaluate(self.mech_cfg(base, m, T), keys, pts)
            tabs[m]["setting"], tabs[m]["keys"] = setting, keys
        return dict(base=base, skeys=list(skeys), SP=np.asarray(SP), S=S, tabs=tabs)

    def _own_box(self, ov, cfgs, m, N, F, seed):
        """``(keys, points)``: ``N`` own-gain triples of ``m`` in a ×/÷``F`` box around ``ov``'s (row 0: ``ov``'s)."""
        okeys = own_keys_of(ov, m)
        v0 = np.asarray([value_of(cfgs[m], k) for k in okeys])
        box = tuple(SweepParam(k, low=v / F, high=v * F, scale="log") for k, v in zip(okeys, v0))
        OP = np.concatenate(
            [v0[None], design_points(SweepSpec(box, design="lhs", samples=N - 1, seed=seed + 1 + MECHS.index(m)))]
        )
        if m == "mit_twisting" and twisting_form(ov) == "classic":
            for i in range(3):
                OP[:, 2 * i + 1] = np.minimum(OP[:, 2 * i + 1], 0.99 * OP[:, 2 * i])
        return okeys, OP

    def robust_search(self, ov: dict, N: int, K: int, F: float = 2.0, sd: float = 0.05, seed: int = 1):
        """Own gains resampled in a ×/÷``F`` box; pick the triple holding all 8 claims most
        often under ``K`` log-normal (``sd``) perturbations of the shared settings (trial 0:
        unperturbed).  ``(new candidate, fraction of trials holding all 8)``."""
        cfgs = self.configs(ov)
        skeys = [k for k in SHARED if k in ov.get("common", {})]
        s0 = np.asarray([float(ov["common"][k]) for k in skeys])
        SPk = s0[None] * np.exp(sd * np.random.default_rng(seed).standard_normal((K, len(skeys))))
        SPk[0] = s0
        R, cand = {}, {}
        for m in MECHS:
            if m == "mit":
                keys, pts = skeys, SPk
            else:
                okeys, OP = cand[m] = self._own_box(ov, cfgs, m, N, F, seed)
                keys, pts = skeys + okeys, np.concatenate([np.tile(SPk, (N, 1)), np.repeat(OP, K, 0)], 1)
            r = self.evaluate(cfgs[m], keys, pts)
            n = len(pts) // K
            R[m] = {c: r[c].reshape(n, K) for c in COLS + ("ok",)}
        C = claims_matrix(R)
        all8, mean_claims, nominal = C.all(-1).mean(-1), C.sum(-1).mean(-1), C[..., 0, :].sum(-1)
        j = np.unravel_index(np.argmax((nominal == 8) * 1000 + all8 * 100 + mean_claims), all8.shape)
        new = ov
        for m, jj in zip(ROBUST, j):
            okeys, OP = cand[m]
            for k, v in zip(okeys, OP[jj]):
                new = set_own(new, m, k, v)
        return new, float(all8[j])

    def perturbation_test(self, ov: dict, K: int, sd: float = 0.05, seed: int = 12345) -> np.ndarray:
        """Out of sample: every tuned number (shared and own, per axis) × exp(``sd`` N(0,1)),
        ``K`` configs; bool ``(K, 8)`` (row 0 unperturbed)."""
        cfgs = self.configs(ov)
        skeys = [k for k in SHARED if k in ov.get("common", {})]
        keys = [(None, k) for k in skeys] + [(m, k) for m in ROBUST for k in own_keys_of(ov, m)]
        v0 = np.asarray([value_of(cfgs[m or "mit"], k) for m, k in keys])
        Pk = v0[None] * np.exp(sd * np.random.default_rng(seed).standard_normal((K, len(keys))))
        Pk[0] = v0
        R = {}
        for m in MECHS:
            mk = skeys if m == "mit" else skeys + own_keys_of(ov, m)  # same key lists as the search: compiled once
            sel = [i for i, (mm, k) in enumerate(keys) if mm is None or mm == m]
            r = self.evaluate(cfgs[m], mk, Pk[:, sel])
            R[m] = {c: r[c][None] for c in COLS + ("ok",)}
        return claims_matrix(R)[0, 0, 0]
