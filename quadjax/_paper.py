"""The paper's comparison (Tables 1–3, Figs 4–26) and its ordering claims.

Mechanisms are objects; their names key the results and their classes give the labels
(``quadjax._registry.label_of``).  The paper's own numbers (``PAPER_TABLES``) and claims
(``CLAIMS``) name the paper's four mechanisms; any other registered mechanism still gets
a row (with "—" for the paper's value) and its curves, and a claim is only checked when
every mechanism it names was run.
"""

from __future__ import annotations

import time
from typing import Callable, Mapping, Sequence

import numpy as np

from ._advice import advised, warn_inert
from ._config import Config
from ._metrics import metrics_row
from ._registry import label_of, name_of, names

__all__ = ["PAPER_TABLES", "CLAIMS", "TABLE_ORDER", "PAPER_MECHANISMS", "CONVERGENCE_TOL", "run_paper",
           "paper_configs", "ordering_claims", "convergence_time", "tables_markdown", "metrics_dict",
           "paper_values"]

#: The paper's Tables 1–3 (L2[e] in degrees, L2[u] in unknown units).
PAPER_TABLES = {
    "pitch": {
        "mit": (0.5452, 0.1565),
        "mit_sm": (0.5333, 0.1528),
        "mit_twisting": (0.0051, 0.0170),
        "mit_hosm": (0.0026, 0.0097),
    },
    "roll": {
        "mit": (0.5191, 1.15806),
        "mit_sm": (0.3571, 1.12103),
        "mit_twisting": (0.0029, 0.0094),
        "mit_hosm": (0.0011, 0.0033),
    },
    "yaw": {
        "mit": (0.0249, 0.0135),
        "mit_sm": (0.0134, 0.0292),
        "mit_twisting": (2.0546, 4.8103),
        "mit_hosm": (1.4752, 6.6313),
    },
}
AXIS_INDEX = {"roll": 0, "pitch": 1, "yaw": 2}
TABLE_ORDER = ("pitch", "roll", "yaw")  # the paper's tables
#: The mechanisms the paper compares (its tables' rows).
PAPER_MECHANISMS = ("mit", "mit_sm", "mit_twisting", "mit_hosm")

_DEC = PAPER_MECHANISMS
#: (id, text, axis, index, order from largest to smallest)
CLAIMS = (
    ("pitch_error", "pitch L2[e]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "pitch", "l2_e", _DEC),
    ("pitch_effort", "pitch L2[u]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "pitch", "l2_u", _DEC),
    ("roll_error", "roll L2[e]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "roll", "l2_e", _DEC),
    ("roll_effort", "roll L2[u]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "roll", "l2_u", _DEC),
    ("yaw_error", "yaw L2[e]: MIT-Twisting > MIT-HOSM > MIT > MIT-SM", "yaw", "l2_e", ("mit_twisting", "mit_hosm", "mit", "mit_sm")),
    ("yaw_effort", "yaw L2[u]: MIT-HOSM > MIT-Twisting > MIT-SM > MIT", "yaw", "l2_u", ("mit_hosm", "mit_twisting", "mit_sm", "mit")),
)
#: The paper's "MIT-HOSM converges fastest" claim (in x and in y).
FASTEST = "mit_hosm"

#: Position tolerance defining convergence in x and y (the paper's "converges fastest").
CONVERGENCE_TOL = 0.05  # [m]


def convergence_time(time_s, err, tol: float = CONVERGENCE_TOL) -> float:
    """Last time ``|err| > tol`` (0 if never; the horizon if it never settles)."""
    err = np.abs(np.asarray(err))
    above = np.nonzero(err > tol)[0]
    if above.size == 0:
        return 0.0
    i = above[-1]
    return float(time_s[i + 1]) if i + 1 < len(time_s) else float(time_s[-1])


def _convergence_claims(results: Mapping[str, dict]) -> list[dict]:
    rivals = [m for m in PAPER_MECHANISMS if m in results]
    out = []
    for axis in ("x", "y"):
        key = f"t_conv_{axis}"
        if FASTEST not in results or not all(key in results[m] for m in rivals):
            continue
        holds = all(results[FASTEST][key] < results[m][key] for m in rivals if m != FASTEST)
        ours = ", ".join(f"{label_of(m)} {results[m][key]:.2f} s" for m in rivals)
        out.append(dict(id=f"hosm_fastest_{axis}", holds=bool(holds), ours=ours,
                        claim=f"{label_of(FASTEST)} converges fastest in {axis} (|e_{axis}| < {CONVERGENCE_TOL} m)"))
    return out


def ordering_claims(results: Mapping[str, dict]) -> list[dict]:
    """Check each of the paper's orderings against our metrics (and convergence times).

    A claim is checked only when every mechanism it names is in ``results``; the
    convergence claims compare MIT-HOSM with the paper's other mechanisms present.
    """
    out = []
    for cid, text, axis, idx, order in CLAIMS:
        if not all(m in results for m in order):
            continue
        vals = [results[m][idx][axis] for m in order]
        holds = all(a > b for a, b in zip(vals, vals[1:]))
        ours = sorted(order, key=lambda m: -results[m][idx][axis])
        out.append(dict(id=cid, claim=text, holds=bool(holds), ours=" > ".join(label_of(m) for m in ours)))
    return out + _convergence_claims(results)


def metrics_dict(m) -> dict:
    """One run's ``Metrics`` as plain values, grouped: ``l2_e``, ``l2_ec``, ``l2_u`` per
    axis name (roll, pitch, yaw; degrees, degrees, rad²/s²), ``pos_rms`` per x, y, z [m],
    then the scalars.  The names are ``METRIC_COLUMNS``'s (``metrics_table``): group
    ``l2_e`` axis ``pitch`` is column ``l2_e_pitch``; plus ``status`` and ``ok``.
    ``fail_time`` is ``inf`` if the run never diverged (``null`` in the JSON files)."""
    flat = metrics_row(m)
    groups = {g: {k[len(g) + 1:]: flat.pop(k) for k in list(flat) if k.rsplit("_", 1)[0] == g and k != "pos_rms_total"}
              for g in ("l2_e", "l2_ec", "l2_u", "pos_rms")}
    return dict(groups, **flat, ok=flat["status"] == "ok")


def paper_configs(cfg: Config, mechanisms: Sequence | None = None) -> dict[str, Config]:
    """``{name: Config}``: ``cfg`` with each mechanism (names or objects; default every
    registered one).  The mechanism ``cfg`` runs keeps its own numbers; a name gets that
    mechanism's defaults, an object is used as given."""
    own = name_of(cfg.mechanism)
    out = {}
    for m in (names("mechanism") if mechanisms is None else mechanisms):
        name = m if isinstance(m, str) else name_of(m)
        out[name] = cfg if (isinstance(m, str) and m == own) else cfg.with_mechanism(m)
    return out


def _one_run(cfg: Config, simulate_fn) -> tuple[dict, object]:
    t_start = time.perf_counter()
    with advised():  # run_paper has said every config's advice, once each
        r = simulate_fn(cfg, log=True)
    res = metrics_dict(r.metrics)
    t = np.asarray(r.log.time)
    err = np.asarray(r.log.position_desired) - np.asarray(r.log.position)
    res["t_conv_x"] = convergence_time(t, err[:, 0])
    res["t_conv_y"] = convergence_time(t, err[:, 1])
    res["wall_s"] = time.perf_counter() - t_start
    return res, r.log


def run_paper(
    configs: Mapping[str, Config] | Config,
    mechanisms: Sequence | None = None,
    progress: Callable[[str], None] | None = None,
    simulate_fn=None,
) -> tuple[dict, dict]:
    """Run the paper's comparison; return ``(results, logs)`` keyed by mechanism name.

    ``configs`` is ``{name: Config}`` (``quadjax.load_paper_configs``: each mechanism
    with its own numbers, e.g. under the ``paper-tuned`` preset) or one ``Config``, run
    with each of ``mechanisms`` (see ``paper_configs``).  ``results[name]`` holds the
    metrics (degrees for angles), the convergence times and the wall time;
    ``logs[name]`` the decimated time series.
    """
    from ._simulate import simulate

    if isinstance(configs, Config):
        configs = paper_configs(configs, mechanisms)
    elif mechanisms is not None:
        raise TypeError("run_paper: give mechanisms only with a single Config (a mapping names its own)")
    simulate_fn = simulate_fn or simulate
    warn_inert(list(configs.values()))  # once each, attributed to the caller
    results, logs = {}, {}
    for i, (name, cfg) in enumerate(configs.items()):
        res, log = _one_run(cfg, simulate_fn)
        results[name], logs[name] = res, log
        if progress:
            progress(
                f"[{i + 1}/{len(configs)}] {label_of(name):<13} pitch L2[e] {res['l2_e']['pitch']:.4f} deg  "
                f"roll {res['l2_e']['roll']:.4f}  yaw {res['l2_e']['yaw']:.4f}  ({res['wall_s']:.1f} s)"
            )
    return results, logs


def paper_values(axis: str, name: str) -> tuple[str, str]:
    """The paper's ``(L2[e], L2[u])`` on ``axis`` for mechanism ``name``, formatted
    (``"—"`` for a mechanism the paper does not have)."""
    v = PAPER_TABLES[axis].get(name)
    return ("—", "—") if v is None else (f"{v[0]:.4f}", f"{v[1]:.4f}")


def _axis_table(n: int, axis: str, results: Mapping[str, dict]) -> list[str]:
    lines = [
        f"## Table {n}: {axis} angle",
        "",
        "| controller | L2[e] ours [deg] | L2[e_c] ours [deg] | L2[u] ours [rad²/s²] | L2[e] paper [deg] | L2[u] paper [?] |",
        "|---|---|---|---|---|---|",
    ]
    for m, r in results.items():
        pe, pu = paper_values(axis, m)
        lines.append(f"| {label_of(m)} | {r['l2_e'][axis]:.4f} | {r['l2_ec'][axis]:.4f} | {r['l2_u'][axis]:.4g} | {pe} | {pu} |")
    return lines + [""]


def tables_markdown(results: Mapping[str, dict], claims: list[dict], header: str = "") -> str:
    """Tables 1–3 in the paper's layout, ours beside the paper's, then the claims."""
    lines = [header] if header else []
    for n, axis in enumerate(TABLE_ORDER, start=1):
        lines += _axis_table(n, axis, results)
    lines += ["## Position", "", "| controller | RMS x [m] | RMS y [m] | t_conv x [s] | t_conv y [s] |", "|---|---|---|---|---|"]
    for m, r in results.items():
        lines.append(f"| {label_of(m)} | {r['pos_rms']['x']:.4f} | {r['pos_rms']['y']:.4f} | {r['t_conv_x']:.2f} | {r['t_conv_y']:.2f} |")
    lines += ["", "## The paper's ordering claims in this run", "", "| claim | holds here | our order |", "|---|---|---|"]
    for c in claims:
        claim = c["claim"].replace("|", "\\|")  # |e_x| would end the cell
        lines.append(f"| {claim} | {'yes' if c['holds'] else 'no'} | {c['ours']} |")
    lines += [
        "",
        "The paper's L2[u] units are unknown (they cannot be rad²/s²), so only orderings of",
        "L2[u] are comparable. The paper's tables head the error column L2[e_θc]; the text",
        "defines L2[e_Θmc]: both are given here (e = Θmc − Θ, e_c = Θc − Θ). A mechanism the",
        "paper does not have shows — for the paper's values.",
        "",
    ]
    return "\n".join(lines)
