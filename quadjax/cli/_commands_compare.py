"""``quadjax compare SPEC.toml --out DIR``: arms × scenarios × seeds, paired differences
(``quadjax.studies.compare``); writes compare.md, compare.csv, study.json, base.toml,
spec.toml, command.json, claims.md (the paper's eight claims, when the arms include
the paper's four mechanisms by name) and (unless ``--no-plots``) the figures in figures/ (strip and
forest plots per scenario, named with the config hash's first 16 hex digits)."""

from __future__ import annotations

from typing import Any

from ..config._configfile import config_to_toml, spec_precision
from ..config._jsonio import dumps_strict
from ..config._provenance import provenance
from ._commands import atomic_write, run_dtype
from ._outdir import check_out, staged_output
from ._rerun import write_command

__all__ = ["cmd_compare"]


def _groups(claims) -> dict[str, list]:
    """The claims per ``"vehicle, scenario"`` (``"scenario"`` without vehicles)."""
    out: dict[str, list] = {}
    for c in claims:
        key = c["scenario"] if c["vehicle"] is None else f"{c['vehicle']}, {c['scenario']}"
        out.setdefault(key, []).append(c)
    return out


def cmd_compare(args) -> int:
    from ..studies._claims_compare import every_paper_claim, has_paper_arms, paper_claims_markdown
    from ..studies._compare import compare, load_compare_spec, spec_to_toml
    from ..studies._paper import claim_counts

    cfg, kwargs = load_compare_spec(args.spec, args.set)
    out = check_out(args.out)
    dtype = run_dtype(args, cfg, recorded=spec_precision(args.spec))
    arms = kwargs["arms"]
    print(
        f"quadjax compare: {len(arms)} arms ({', '.join(arms)}), scenarios {kwargs['scenarios'] or ['turbulence']}, "
        + (f"vehicles {kwargs['vehicles']}, " if kwargs.get("vehicles") else "")
        + f"seeds {kwargs['seeds']}, {cfg.sim.duration:g} s, {dtype}",
        flush=True,
    )
    res = compare(cfg, progress=not args.quiet, **kwargs)
    prov = provenance(dtype)
    with staged_output(out, "compare", prov) as tmp:
        atomic_write(tmp / "compare.md", "# quadjax compare\n\n" + res.table_markdown())
        atomic_write(tmp / "compare.csv", res.to_csv())
        study: dict[str, Any] = dict(config_hash=res.config_hash, seeds=list(res.seeds), scenarios=list(res.scenarios))
        if res.vehicles:
            study["vehicles"] = list(res.vehicles)
        claims = None
        if has_paper_arms(res):  # the paper's eight claims through the comparisons (claims.md)
            claims = every_paper_claim(res)
            atomic_write(tmp / "claims.md", paper_claims_markdown(res, claims))
            study["paper_claims"] = claims
        figures: list[str] = []
        if not args.no_plots:
            from ..viz._plots_compare import plot_compare

            figures = [f"figures/{p.name}" for p in plot_compare(res, tmp / "figures")]
            study["figures"] = figures
        study["provenance"] = prov
        atomic_write(tmp / "study.json", dumps_strict(study, indent=2))
        atomic_write(tmp / "base.toml", config_to_toml(cfg, precision=dtype, provenance=prov))
        atomic_write(tmp / "spec.toml", spec_to_toml(kwargs))
        write_command(tmp, args, "spec.toml", dtype)
    found = [c for c in res.comparisons if c.result is not None and c.result.verdict != "no difference"]
    skipped = sum(c.result is None for c in res.comparisons)
    print(
        f"{len(res.comparisons)} comparisons: {len(found)} with a verdict, {skipped} not compared (diverged runs); "
        f"config hash {res.config_hash[:16]}"
    )
    for key, group in _groups(claims or []).items():
        print(f"paper claims ({key}): {claim_counts(group)}")
    print(
        f"wrote {out}/compare.md, compare.csv, study.json, base.toml, spec.toml, command.json"
        + (", claims.md" if claims is not None else "")
        + "".join(f", {f}" for f in figures)
    )
    return 0
