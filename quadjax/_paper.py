"""The paper's comparison (Tables 1–3, Figs 4–26) and its ordering claims (SPEC §11)."""

from __future__ import annotations

import time
from typing import Callable, Mapping

import numpy as np

from ._config import Config
from ._params import MECHANISMS

__all__ = ["PAPER_TABLES", "CLAIMS", "run_paper", "ordering_claims", "convergence_time", "tables_markdown"]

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
LABELS = {"mit": "MIT", "mit_sm": "MIT-SM", "mit_twisting": "MIT-Twisting", "mit_hosm": "MIT-HOSM"}

_DEC = ("mit", "mit_sm", "mit_twisting", "mit_hosm")
#: (id, text, axis, index, order from largest to smallest)
CLAIMS = (
    ("pitch_error", "pitch L2[e]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "pitch", "l2_e", _DEC),
    ("pitch_effort", "pitch L2[u]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "pitch", "l2_u", _DEC),
    ("roll_error", "roll L2[e]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "roll", "l2_e", _DEC),
    ("roll_effort", "roll L2[u]: MIT > MIT-SM > MIT-Twisting > MIT-HOSM", "roll", "l2_u", _DEC),
    ("yaw_error", "yaw L2[e]: MIT-Twisting > MIT-HOSM > MIT > MIT-SM", "yaw", "l2_e", ("mit_twisting", "mit_hosm", "mit", "mit_sm")),
    ("yaw_effort", "yaw L2[u]: MIT-HOSM > MIT-Twisting > MIT-SM > MIT", "yaw", "l2_u", ("mit_hosm", "mit_twisting", "mit_sm", "mit")),
)

#: Position tolerance defining convergence in x and y (SPEC §11's "converges fastest").
CONVERGENCE_TOL = 0.05  # [m]


def convergence_time(time_s, err, tol: float = CONVERGENCE_TOL) -> float:
    """Last time ``|err| > tol`` (0 if never; the horizon if it never settles)."""
    err = np.abs(np.asarray(err))
    above = np.nonzero(err > tol)[0]
    if above.size == 0:
        return 0.0
    i = above[-1]
    return float(time_s[min(i + 1, len(time_s) - 1)]) if i + 1 < len(time_s) else float(time_s[-1])


def ordering_claims(results: Mapping[str, dict]) -> list[dict]:
    """Check each of the paper's orderings against our metrics (and convergence times)."""
    out = []
    for cid, text, axis, idx, order in CLAIMS:
        if not all(m in results for m in order):
            continue
        vals = [results[m][idx][axis] for m in order]
        holds = all(a > b for a, b in zip(vals, vals[1:]))
        ours = sorted(order, key=lambda m: -results[m][idx][axis])
        out.append(dict(id=cid, claim=text, holds=bool(holds), ours=" > ".join(LABELS[m] for m in ours)))
    for axis in ("x", "y"):
        key = f"t_conv_{axis}"
        if all(key in r for r in results.values()) and "mit_hosm" in results:
            best = min(results, key=lambda m: results[m][key])
            holds = best == "mit_hosm" and all(
                results["mit_hosm"][key] < results[m][key] for m in results if m != "mit_hosm"
            )
            ours = ", ".join(f"{LABELS[m]} {results[m][key]:.2f} s" for m in results)
            out.append(dict(id=f"hosm_fastest_{axis}", claim=f"MIT-HOSM converges fastest in {axis} (|e_{axis}| < {CONVERGENCE_TOL} m)", holds=bool(holds), ours=ours))
    return out


def _metrics_dict(m) -> dict:
    axes = ("roll", "pitch", "yaw")
    f = lambda a: {ax: float(v) for ax, v in zip(axes, np.asarray(a, dtype=np.float64))}  # noqa: E731
    return dict(
        l2_e=f(m.l2_e),
        l2_ec=f(m.l2_ec),
        l2_u=f(m.l2_u),
        pos_rms={ax: float(v) for ax, v in zip("xyz", np.asarray(m.pos_rms, dtype=np.float64))},
        pos_rms_total=float(m.pos_rms_total),
        max_angle_deg=float(m.max_angle),
        ok=bool(m.ok),
        fail_time=float(m.fail_time),
    )


def run_paper(
    cfg: Config,
    mechanisms=MECHANISMS,
    progress: Callable[[str], None] | None = None,
    simulate_fn=None,
) -> tuple[dict, dict]:
    """Run every mechanism on ``cfg``; return ``(results, logs)``.

    ``results[mech]`` holds the metrics (degrees for angles) and convergence times;
    ``logs[mech]`` the decimated time series.
    """
    from ._simulate import simulate

    simulate_fn = simulate_fn or simulate
    results, logs = {}, {}
    for i, m in enumerate(mechanisms):
        t_start = time.perf_counter()
        r = simulate_fn(cfg.with_mechanism(m), log=True)
        res = _metrics_dict(r.metrics)
        log = r.log
        t = np.asarray(log.time)
        err = np.asarray(log.position_desired) - np.asarray(log.position)
        res["t_conv_x"] = convergence_time(t, err[:, 0])
        res["t_conv_y"] = convergence_time(t, err[:, 1])
        res["wall_s"] = time.perf_counter() - t_start
        results[m], logs[m] = res, log
        if progress:
            progress(
                f"[{i + 1}/{len(mechanisms)}] {LABELS[m]:<13} pitch L2[e] {res['l2_e']['pitch']:.4f} deg  "
                f"roll {res['l2_e']['roll']:.4f}  yaw {res['l2_e']['yaw']:.4f}  ({res['wall_s']:.1f} s)"
            )
    return results, logs


def tables_markdown(results: Mapping[str, dict], claims: list[dict], header: str = "") -> str:
    """Tables 1–3 in the paper's layout, ours beside the paper's, then the claims."""
    lines = [header] if header else []
    for n, axis in enumerate(TABLE_ORDER, start=1):
        lines += [
            f"## Table {n}: {axis} angle",
            "",
            "| controller | L2[e] ours [deg] | L2[e_c] ours [deg] | L2[u] ours [rad²/s²] | L2[e] paper [deg] | L2[u] paper [?] |",
            "|---|---|---|---|---|---|",
        ]
        for m, r in results.items():
            pe, pu = PAPER_TABLES[axis][m]
            lines.append(
                f"| {LABELS[m]} | {r['l2_e'][axis]:.4f} | {r['l2_ec'][axis]:.4f} | {r['l2_u'][axis]:.4g} | {pe:.4f} | {pu:.4f} |"
            )
        lines.append("")
    lines += ["## Position", "", "| controller | RMS x [m] | RMS y [m] | t_conv x [s] | t_conv y [s] |", "|---|---|---|---|---|"]
    for m, r in results.items():
        lines.append(f"| {LABELS[m]} | {r['pos_rms']['x']:.4f} | {r['pos_rms']['y']:.4f} | {r['t_conv_x']:.2f} | {r['t_conv_y']:.2f} |")
    lines += ["", "## The paper's ordering claims in this run", "", "| claim | holds here | our order |", "|---|---|---|"]
    for c in claims:
        lines.append(f"| {c['claim']} | {'yes' if c['holds'] else 'no'} | {c['ours']} |")
    lines += [
        "",
        "The paper's L2[u] units are unknown (they cannot be rad²/s²), so only orderings of",
        "L2[u] are comparable. The paper's tables head the error column L2[e_θc]; the text",
        "defines L2[e_Θmc]: both are given here (e = Θmc − Θ, e_c = Θc − Θ).",
        "",
    ]
    return "\n".join(lines)
