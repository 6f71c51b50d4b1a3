"""``quadjax boundaries SPEC.toml --out DIR``: the failure boundary of every arm on every
vehicle in one key (``quadjax.studies.boundaries``; e.g. the delay margins); writes
boundaries.md, boundaries.json, base.toml, spec.toml, command.json and (unless
``--no-plots``) figures/boundaries_HASH16.png.  The rows finished so far are kept in a
journal beside ``DIR`` (``.DIR.boundaries-journal.json``), so a rerun after an
interruption computes only the rest; it is removed once ``DIR`` is complete."""

from __future__ import annotations

from ..config._configfile import config_to_toml, spec_precision
from ..config._jsonio import dumps_strict
from ..config._provenance import provenance
from ._commands import atomic_write, run_dtype
from ._outdir import check_out, staged_output
from ._rerun import write_command

__all__ = ["cmd_boundaries"]


def cmd_boundaries(args) -> int:
    from ..studies._boundaries import boundaries, boundary_spec_to_toml, load_boundary_spec

    cfg, kwargs = load_boundary_spec(args.spec, args.set)
    out = check_out(args.out)
    dtype = run_dtype(args, cfg, recorded=spec_precision(args.spec))
    arms = kwargs["arms"]
    print(
        f"quadjax boundaries: {kwargs['key']} in [{kwargs['low']:g}, {kwargs['high']:g}], {len(arms)} arms "
        f"({', '.join(arms)})"
        + (f", vehicles {kwargs['vehicles']}" if kwargs.get("vehicles") else "")
        + f", {cfg.sim.duration:g} s, {dtype}",
        flush=True,
    )
    journal = out.parent / f".{out.name}.boundaries-journal.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    res = boundaries(cfg, dtype=dtype, progress=not args.quiet, journal=journal, **kwargs)
    prov = provenance(dtype)
    with staged_output(out, "boundaries", prov) as tmp:
        atomic_write(tmp / "boundaries.md", res.markdown())
        study = dict(res.to_dict(), provenance=prov)
        figures: list[str] = []
        if not args.no_plots:
            from ..viz._plots_boundaries import plot_boundaries

            figures = [f"figures/{p.name}" for p in plot_boundaries(res, tmp / "figures")]
            study["figures"] = figures
        atomic_write(tmp / "boundaries.json", dumps_strict(study, indent=2))
        atomic_write(tmp / "base.toml", config_to_toml(cfg, precision=dtype, provenance=prov))
        atomic_write(tmp / "spec.toml", boundary_spec_to_toml(kwargs))
        write_command(tmp, args, "spec.toml", dtype)
    journal.unlink(missing_ok=True)
    found = sum(r.boundary.found for r in res.rows)
    print(
        f"{len(res.rows)} rows: {found} with a boundary, {len(res.rows) - found} without; "
        f"study hash {res.study_hash[:16]}"
    )
    print(
        "wrote "
        + ", ".join(
            f"{out}/{f}"
            for f in ("boundaries.md", "boundaries.json", "base.toml", "spec.toml", "command.json", *figures)
        )
    )
    return 0
