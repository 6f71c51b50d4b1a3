"""The paper's comparison (Tables 1–3, Figs 4–26) and its ordering claims.

Mechanisms are objects; their names key the results and their classes give the labels
(``quadjax.core._registry.label_of``).  The paper's own numbers (``PAPER_TABLES``) and claims
(``CLAIMS``) name the paper's four mechanisms; any other registered mechanism still gets
a row (with "—" for the paper's value) and its curves, and a claim is only checked when
every mechanism it names was run.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..config._advice import QuadjaxInertSettingWarning, advised, controller_reads, warn_inert
from ..config._config import Config
from ..core._errors import ConfigError
from ..core._metrics import CONVERGENCE_TOL, default_metrics, index_fields, metrics_row
from ..core._registry import label_of, name_of, names

__all__ = [
    "PAPER_TABLES",
    "CLAIMS",
    "TABLE_ORDER",
    "PAPER_MECHANISMS",
    "CONVERGENCE_TOL",
    "run_paper",
    "paper_configs",
    "ordering_claims",
    "convergence_time",
    "tables_markdown",
    "metrics_dict",
    "paper_values",
    "is_diverged",
    "failure_text",
    "claim_counts",
    "claim_verdict",
    "progress_line",
]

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
    (
        "yaw_error",
        "yaw L2[e]: MIT-Twisting > MIT-HOSM > MIT > MIT-SM",
        "yaw",
        "l2_e",
        ("mit_twisting", "mit_hosm", "mit", "mit_sm"),
    ),
    (
        "yaw_effort",
        "yaw L2[u]: MIT-HOSM > MIT-Twisting > MIT-SM > MIT",
        "yaw",
        "l2_u",
        ("mit_hosm", "mit_twisting", "mit_sm", "mit"),
    ),
)
#: The paper's "MIT-HOSM converges fastest" claim (in x and in y).
FASTEST = "mit_hosm"


def convergence_time(time_s, err, tol: float = CONVERGENCE_TOL) -> float | None:
    """The time after which ``|err| <= tol`` for good: the sample after the last one with
    ``|err| > tol`` (0 if there is none); ``None`` ("never") if ``|err| > tol`` (or
    ``err`` is not finite) at the last sample, since a convergence that did not happen
    within the horizon has no time."""
    err = np.abs(np.asarray(err, dtype=np.float64))
    above = np.nonzero(~(err <= tol))[0]  # NaN counts as not converged
    if above.size == 0:
        return 0.0
    i = above[-1]
    return float(time_s[i + 1]) if i + 1 < len(time_s) else None


def is_diverged(r: Mapping) -> bool:
    """True if the run of ``r`` (a ``results`` entry or ``metrics_dict``) diverged."""
    return r.get("status") == "diverged" or not r.get("ok", True)


def failure_text(r: Mapping) -> str:
    """``"diverged (gain) at 0.417 s"`` for a diverged run's ``r``, ``""`` for a healthy one."""
    return f"diverged ({r['fail_reason']}) at {float(r['fail_time']):.4g} s" if is_diverged(r) else ""


def _who_diverged(results: Mapping[str, dict], order: Sequence[str]) -> str:
    """``"MIT diverged (gain) at 0.417 s; ..."`` over the mechanisms of ``order`` that diverged."""
    return "; ".join(f"{label_of(m)} {failure_text(r)}" for m, r in results.items() if m in order and is_diverged(r))


def _verdict(pairs: Sequence[tuple[float, float]]) -> bool | None:
    """A claim that each ``a > b`` strictly: True if all are, False if some ``a < b``,
    None (undecided) if none is reversed but some are ties."""
    if all(a > b for a, b in pairs):
        return True
    return False if any(a < b for a, b in pairs) else None


def _claim(cid: str, text: str, holds: bool | None, ours: str, why: str = "") -> dict:
    """A claim's record: ``holds`` True/False/None, ``status`` holds/fails/undecided and,
    for an undecided claim, ``why``."""
    status = "undecided" if holds is None else "holds" if holds else "fails"
    return dict(id=cid, claim=text, holds=holds, status=status, why=why or None, ours=ours)


def _t_text(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f} s"


def _convergence_claim(results: Mapping[str, dict], rivals: Sequence[str], axis: str) -> dict:
    key = f"t_conv_{axis}"
    text = f"{label_of(FASTEST)} converges fastest in {axis} (|e_{axis}| < {CONVERGENCE_TOL} m)"
    cid = f"hosm_fastest_{axis}"
    why = _who_diverged(results, rivals)
    if why:
        ours = ", ".join(
            f"{label_of(m)} {'diverged' if is_diverged(results[m]) else _t_text(results[m][key])}" for m in rivals
        )
        return _claim(cid, text, None, ours, why)
    t = {m: np.inf if results[m][key] is None else results[m][key] for m in rivals}  # never: after any time
    ours = ", ".join(f"{label_of(m)} {_t_text(results[m][key])}" for m in rivals)
    holds = _verdict([(t[m], t[FASTEST]) for m in rivals if m != FASTEST])
    if holds is None:
        tied = [label_of(m) for m in rivals if m != FASTEST and t[m] == t[FASTEST]]
        why = (
            "no mechanism converges within the horizon"
            if all(v == np.inf for v in t.values())
            else f"{label_of(FASTEST)} ties with {', '.join(tied)} at {_t_text(results[FASTEST][key])}"
        )
    return _claim(cid, text, holds, ours, why)


def _convergence_claims(results: Mapping[str, dict]) -> list[dict]:
    rivals = [m for m in PAPER_MECHANISMS if m in results]
    return [
        _convergence_claim(results, rivals, axis)
        for axis in ("x", "y")
        if FASTEST in results and all(f"t_conv_{axis}" in results[m] for m in rivals)
    ]


def _ordering_claim(results: Mapping[str, dict], cid, text, axis, idx, order) -> dict:
    why = _who_diverged(results, order)
    if why:  # a diverged run's indices are not results: no order is claimed on them
        healthy = [m for m in order if not is_diverged(results[m])]
        ranked = sorted(healthy, key=lambda m: -results[m][idx][axis])
        gone = ", ".join(label_of(m) for m in order if is_diverged(results[m]))
        ours = " > ".join(label_of(m) for m in ranked) + (" " if ranked else "") + f"({gone} diverged)"
        return _claim(cid, text, None, ours, why)
    vals = [results[m][idx][axis] for m in order]
    holds = _verdict(list(zip(vals, vals[1:])))
    ours = " > ".join(label_of(m) for m in sorted(order, key=lambda m: -results[m][idx][axis]))
    tied = [
        f"{label_of(a)} = {label_of(b)}"
        for a, b in zip(order, order[1:])
        if results[a][idx][axis] == results[b][idx][axis]
    ]
    return _claim(cid, text, holds, ours, "" if holds is not None else "tie: " + ", ".join(tied))


def ordering_claims(results: Mapping[str, dict]) -> list[dict]:
    """Check each of the paper's orderings against our metrics (and convergence times).

    Each claim is a dict: ``id``, ``claim``, ``holds`` (True, False or None), ``status``
    (``"holds"``, ``"fails"``, ``"undecided"``), ``why`` (what left it undecided, else
    None) and ``ours`` (our order or times).  A claim naming a mechanism whose run
    diverged is undecided (a diverged run's indices cover only the time before it
    failed; nothing is compared on them), and so is one that a tie leaves open.  A
    mechanism that never converges (``t_conv`` None) converges after any that does.

    A claim is checked only when every mechanism it names is in ``results``; the
    convergence claims compare MIT-HOSM with the paper's other mechanisms present.
    """
    out = [_ordering_claim(results, *c) for c in CLAIMS if all(m in results for m in c[4])]
    return out + _convergence_claims(results)


def _status(c: Mapping) -> str:
    """A claim's ``status`` (from ``holds`` for a claim record without one)."""
    return c.get("status") or ("undecided" if c["holds"] is None else "holds" if c["holds"] else "fails")


def claim_counts(claims: Sequence[dict]) -> str:
    """``"2 hold, 1 fail, 5 undecided (of 8)"``."""
    n = {s: sum(_status(c) == s for c in claims) for s in ("holds", "fails", "undecided")}
    return f"{n['holds']} hold, {n['fails']} fail, {n['undecided']} undecided (of {len(claims)})"


def _grouped(m, values, fill=None) -> dict:
    """One run's indices (``values``: ``m.indices`` or ``m.partial``) grouped by the metrics'
    fields: a per-axis field as ``{axis: value}`` (``l2_e`` per roll, pitch, yaw; ``pos_rms``
    per x, y, z), a scalar as itself, under the field's column name; ``fill`` replaces
    every value."""
    out = {}
    for f in m.fields:
        v = np.asarray(values[f.name], dtype=np.float64).reshape(-1)
        v = np.full(v.shape, fill) if fill is not None else v
        out[f.column or f.name] = {a: float(x) for a, x in zip(f.axes, v)} if f.axes else float(v[0])
    return out


def metrics_dict(m) -> dict:
    """One run's ``Metrics`` as plain values: first ``status`` (``"ok"``/``"diverged"``),
    ``ok``, ``fail_time`` (``inf`` if the run never diverged; ``null`` in the JSON files)
    and ``fail_reason``; then every metric field in order, a per-axis one grouped per axis
    name (``l2_e``, ``l2_ec``, ``l2_u`` per roll, pitch, yaw; ``pos_rms`` per x, y, z), then
    the scalars.  The names are the table columns' (``metrics_table``): group ``l2_e`` axis
    ``pitch`` is column ``l2_e_pitch``.

    A diverged run's indices are ``inf`` (``null`` in JSON: they are not results); the
    values over ``[t0, fail_time)`` are under ``partial`` (same layout), for a diverged
    run only."""
    flat = metrics_row(m)
    head = dict(status=flat.pop("status"), ok=flat["fail_time"] == np.inf)
    head.update(fail_time=flat.pop("fail_time"), fail_reason=flat.pop("fail_reason"))
    if head["ok"]:
        return dict(head, **_grouped(m, m.indices))
    return dict(head, **_grouped(m, m.indices, fill=np.inf), partial=_grouped(m, m.partial))


def paper_configs(cfg: Config, mechanisms: Sequence | None = None) -> dict[str, Config]:
    """``{name: Config}``: ``cfg`` with each mechanism (names or objects; default every
    registered one).  The mechanism ``cfg`` runs keeps its own numbers; a name gets that
    mechanism's defaults, an object is used as given."""
    own = name_of(cfg.mechanism)
    out = {}
    for m in names("mechanism") if mechanisms is None else mechanisms:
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
    for i, axis in enumerate("xy"):  # a diverged run has no convergence time
        res[f"t_conv_{axis}"] = None if is_diverged(res) else convergence_time(t, err[:, i])
    res["wall_s"] = time.perf_counter() - t_start
    return res, r.log


def progress_line(i: int, n: int, name: str, res: Mapping) -> str:
    """``[1/4] MIT  pitch L2[e] ... deg`` or, for a diverged run, ``[1/4] MIT  diverged ...``."""
    head = f"[{i}/{n}] {label_of(name):<13} "
    if is_diverged(res):
        return head + f"{failure_text(res)}: its indices are not results  ({res['wall_s']:.1f} s)"
    e = res["l2_e"]
    return head + f"pitch L2[e] {e['pitch']:.4f} deg  roll {e['roll']:.4f}  yaw {e['yaw']:.4f}  ({res['wall_s']:.1f} s)"


#: The indices Tables 1–3 and the position table show; every other metric is in *Other indices*.
_PAPER_FIELDS = ("l2_e", "l2_ec", "l2_u", "pos_rms")
#: The indices the tables and claims read (each config's metrics must produce them).
PAPER_INDICES = (*_PAPER_FIELDS, "pos_rms_total")


def run_paper(
    configs: Mapping[str, Config] | Config,
    mechanisms: Sequence | None = None,
    progress: Callable[[str], None] | None = None,
    simulate_fn=None,
) -> tuple[dict, dict]:
    """Run the paper's comparison; return ``(results, logs)`` keyed by mechanism name.

    ``configs`` is ``{name: Config}`` (``quadjax.config.load_paper_configs``: each mechanism
    with its own numbers, e.g. under the ``paper-tuned`` preset) or one ``Config``, run
    with each of ``mechanisms`` (see ``paper_configs``).  ``results[name]`` holds the
    metrics (degrees for angles; ``metrics_dict``: a diverged run's are ``inf``, its
    truncated ones under ``partial``), the convergence times ``t_conv_x``, ``t_conv_y``
    (None: never within the horizon, or the run diverged) and the wall time;
    ``logs[name]`` the decimated time series.
    """
    from ..config._run import simulate

    if isinstance(configs, Config):
        configs = paper_configs(configs, mechanisms)
    elif mechanisms is not None:
        raise TypeError("run_paper: give mechanisms only with a single Config (a mapping names its own)")
    simulate_fn = simulate_fn or simulate
    for name, cfg in configs.items():
        have = {f.name for f in index_fields(cfg.metrics)}
        missing = [n for n in PAPER_INDICES if n not in have]
        if missing:
            raise ConfigError(
                "metrics",
                [m.name for m in cfg.metrics],
                f"the paper comparison ({name}) reads the paper's indices {', '.join(PAPER_INDICES)} "
                f"(Tables 1-3, the position table and the claims); {', '.join(missing)} missing: "
                f"keep the metrics {', '.join(_PAPER_FIELDS[:-1])} and {_PAPER_FIELDS[-1]} (others may be added)",
            )
    deaf = sorted({label_of(c.controller) for c in configs.values() if not controller_reads(c, "mechanism")})
    if len(configs) > 1 and deaf:
        warnings.warn(
            f"controller {', '.join(deaf)} does not read the mechanism: the comparison's runs differ only in "
            "what it reads (the paper's rows compare mechanisms inside the adaptive_pd controller)",
            QuadjaxInertSettingWarning,
            stacklevel=2,
        )
    warn_inert(list(configs.values()))  # once each, attributed to the caller
    results, logs = {}, {}
    for i, (name, cfg) in enumerate(configs.items()):
        res, log = _one_run(cfg, simulate_fn)
        results[name], logs[name] = res, log
        if progress:
            progress(progress_line(i + 1, len(configs), name, res))
    return results, logs


def paper_values(axis: str, name: str) -> tuple[str, str]:
    """The paper's ``(L2[e], L2[u])`` on ``axis`` for mechanism ``name``, formatted
    (``"—"`` for a mechanism the paper does not have)."""
    v = PAPER_TABLES[axis].get(name)
    return ("—", "—") if v is None else (f"{v[0]:.4f}", f"{v[1]:.4f}")


def _num(r: Mapping, v, fmt: str) -> str:
    """A cell of ours: ``"diverged"`` for a diverged run, ``"never"`` for a time that did
    not happen, else ``v`` formatted (``"not finite"`` if it is not)."""
    if is_diverged(r):
        return "diverged"
    if v is None:
        return "never"
    return format(v, fmt) if np.isfinite(v) else "not finite"


def _axis_table(n: int, axis: str, results: Mapping[str, dict]) -> list[str]:
    lines = [
        f"## Table {n}: {axis} angle",
        "",
        "| controller | L2[e] ours [deg] | L2[e_c] ours [deg] | L2[u] "
        "ours [rad²/s²] | L2[e] paper [deg] | L2[u] paper [?] |",
        "|---|---|---|---|---|---|",
    ]
    for m, r in results.items():
        pe, pu = paper_values(axis, m)
        e = failure_text(r) or _num(r, r["l2_e"][axis], ".4f")
        lines.append(
            f"| {label_of(m)} | {e} | {_num(r, r['l2_ec'][axis], '.4f')} "
            f"| {_num(r, r['l2_u'][axis], '.4g')} | {pe} | {pu} |"
        )
    return lines + [""]


def _position_table(results: Mapping[str, dict]) -> list[str]:
    lines = [
        "## Position",
        "",
        "| controller | RMS x [m] | RMS y [m] | t_conv x [s] | t_conv y [s] |",
        "|---|---|---|---|---|",
    ]
    for m, r in results.items():
        x = failure_text(r) or _num(r, r["pos_rms"]["x"], ".4f")
        lines.append(
            f"| {label_of(m)} | {x} | {_num(r, r['pos_rms']['y'], '.4f')} | {_num(r, r['t_conv_x'], '.2f')} "
            f"| {_num(r, r['t_conv_y'], '.2f')} |"
        )
    return lines + [
        "",
        f"t_conv: the time after which |e| stays within {CONVERGENCE_TOL} m; never: not within the horizon.",
        "",
    ]


def _other_table(results: Mapping[str, dict], fields) -> list[str]:
    """Every other metric field of the runs (built-in or registered), one column each."""
    cols = [
        (f, c, a)
        for f in fields
        if (f.column or f.name) not in _PAPER_FIELDS
        for c, a in (zip(f.columns, f.axes) if f.axes else [(f.column or f.name, None)])
    ]
    if not cols:
        return []
    head = [f"{f.label}{' ' + a if a else ''} [{f.unit}]" for f, _, a in cols]
    lines = ["## Other indices", "", "| controller | " + " | ".join(head) + " |", "|---" * (len(cols) + 1) + "|"]
    for m, r in results.items():
        cells = []
        for f, _c, a in cols:
            v = r.get(f.column or f.name)
            v = v.get(a) if isinstance(v, dict) else v
            cells.append(_num(r, v, ".4g"))
        cells[0] = failure_text(r) or cells[0]  # a diverged run says when and why, as in Tables 1-3
        lines.append(f"| {label_of(m)} | " + " | ".join(cells) + " |")
    return lines + [""]


def _diverged_section(results: Mapping[str, dict]) -> list[str]:
    """The note on the diverged runs, with their partial indices (clearly not results)."""
    gone = {m: r for m, r in results.items() if is_diverged(r)}
    if not gone:
        return []
    lines = [
        "## Diverged runs",
        "",
        "These runs diverged: their indices above read diverged and every claim naming them is undecided.",
        "For diagnosis only, their **partial** indices over [t0, fail time) (not comparable with a",
        "finished run's):",
        "",
        "| controller | fail time [s] (criterion) | partial L2[e] pitch / "
        "roll / yaw [deg] | partial L2[u] pitch / roll / yaw [rad²/s²] |",
        "|---|---|---|---|",
    ]
    for m, r in gone.items():
        p = r.get("partial") or {}
        e = " / ".join(f"{p['l2_e'][a]:.4f}" for a in TABLE_ORDER) if "l2_e" in p else "—"
        u = " / ".join(f"{p['l2_u'][a]:.4g}" for a in TABLE_ORDER) if "l2_u" in p else "—"
        lines.append(f"| {label_of(m)} | {float(r['fail_time']):.4g} ({r['fail_reason']}) | {e} | {u} |")
    return lines + [""]


def claim_verdict(c: Mapping) -> str:
    """``"yes"``, ``"no"`` or ``"undecided (MIT diverged (gain) at 0.417 s)"``."""
    return {"holds": "yes", "fails": "no"}.get(_status(c)) or f"undecided ({c.get('why') or 'no reason given'})"


def _warning(results: Mapping[str, dict]) -> list[str]:
    gone = [f"{label_of(m)} {failure_text(r)}" for m, r in results.items() if is_diverged(r)]
    if not gone:
        return []
    return [
        f"**Diverged: {'; '.join(gone)}.** Their indices are not results (see *Diverged runs*); every claim "
        "naming them is undecided.",
        "",
    ]


def tables_markdown(results: Mapping[str, dict], claims: list[dict], header: str = "", fields=None) -> str:
    """Tables 1–3 in the paper's layout, ours beside the paper's, the position table, every
    other metric field (``fields``: the runs' ``Metrics.fields``; default the registered
    metrics'), then the claims (a diverged mechanism's cells read diverged; its partial
    indices are in a note)."""
    lines = ([header] if header else []) + _warning(results)
    for n, axis in enumerate(TABLE_ORDER, start=1):
        lines += _axis_table(n, axis, results)
    fields = index_fields(default_metrics()) if fields is None else fields
    lines += _position_table(results) + _other_table(results, fields) + _diverged_section(results)
    lines += [
        "## The paper's ordering claims in this run",
        "",
        claim_counts(claims),
        "",
        "| claim | holds here | our order |",
        "|---|---|---|",
    ]
    for c in claims:
        cells = (c["claim"], claim_verdict(c), c["ours"])
        lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")  # |e_x| would end the cell
    lines += [
        "",
        "A claim naming a diverged mechanism, or left open by a tie, is undecided: it is counted neither as",
        "holding nor as failing.",
        "The paper's L2[u] units are unknown (they cannot be rad²/s²), so only orderings of",
        "L2[u] are comparable. The paper's tables head the error column L2[e_θc]; the text",
        "defines L2[e_Θmc]: both are given here (e = Θmc − Θ, e_c = Θc − Θ). A mechanism the",
        "paper does not have shows — for the paper's values.",
        "",
    ]
    return "\n".join(lines)
