"""Command line: ``quadjax simulate | paper | sweep | tune | robustness | config``.

Names (mechanisms, models, disturbance and noise kinds) are checked against the registry
when a command runs, so a mechanism registered by the caller is accepted; a bad name is
one ``quadjax: error: ...`` line and exit status 2, before anything is compiled or
written.  0.1.0 keys still load; each translation warning is printed once, as one
``quadjax: warning: ...`` line on stderr.  The commands are in ``_commands`` and
``_commands_study``.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from ._commands import cmd_config, cmd_paper, cmd_simulate
from ._commands_study import cmd_robustness, cmd_sweep, cmd_tune
from ._errors import ConfigError
from ._legacy import QuadjaxDeprecationWarning

__all__ = ["main", "build_parser", "COMMANDS"]

COMMANDS = {"simulate": cmd_simulate, "paper": cmd_paper, "sweep": cmd_sweep, "tune": cmd_tune,
            "robustness": cmd_robustness, "config": cmd_config}


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", help="TOML experiment file (default: the paper preset)")
    p.add_argument("--preset", default=None, help="base preset: paper, os4 or paper-tuned (default: the file's `preset`, else paper)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one key, e.g. --set sim.dt=0.002 or --set mechanism.alpha_p=0.01 (repeatable)")
    p.add_argument("--model", metavar="NAME", help="plant model, a registered name such as reduced or full (sets model)")
    p.add_argument("--x64", action="store_true", help="compute in float64 (default float32)")


def _add_simulate(sub) -> None:
    s = sub.add_parser("simulate", help="run one closed-loop simulation and write run.npz, metrics.json, config.toml and figures")
    _common(s)
    s.add_argument("--mechanism", metavar="NAME", help="adjustment mechanism, a registered name such as mit_sm (applied before --set)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--no-plots", action="store_true", help="skip the figures")


def _add_paper(sub) -> None:
    p = sub.add_parser("paper", help="the main job: every registered mechanism on the paper preset, Tables 1-3 and Figs 4-26")
    _common(p)
    p.add_argument("--out", default="quadjax-paper", help="output directory (default: ./quadjax-paper)")


def _add_sweep(sub) -> None:
    w = sub.add_parser("sweep", help="sweep thousands of settings (vmapped, chunked, resumable); writes results.csv, manifest.json and plots")
    w.add_argument("spec", help="sweep spec TOML (base config, mechanisms, swept keys with ranges)")
    w.add_argument("--out", required=True, help="output directory")
    w.add_argument("--resume", action="store_true", help="continue an interrupted sweep in --out")
    w.add_argument("--chunk", type=int, default=None, help="members per compiled call (default: from a memory budget)")
    w.add_argument("--index", default="l2_e_pitch", help="index for the plots and the best-members table (default l2_e_pitch)")
    w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a base-config key")
    w.add_argument("--x64", action="store_true", help="compute in float64")
    w.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_tune(sub) -> None:
    t = sub.add_parser("tune", help="gradient-based tuning of mechanism / reference-model parameters (optax); writes the tuned config.toml")
    _common(t)
    t.add_argument("--mechanism", metavar="NAME", help="adjustment mechanism to tune, a registered name (applied before --set)")
    t.add_argument("--params", required=True, help="comma-separated: gamma, beta, alpha, lambda, zeta, omega_n, k_theta, kp0, kd0, or dotted keys")
    t.add_argument("--steps", type=int, default=50, help="optimizer steps (default 50)")
    t.add_argument("--out", required=True, help="output directory")
    t.add_argument("--lr", type=float, default=0.2, help="Adam learning rate in log-parameter units (default 0.2)")
    t.add_argument("--starts", type=int, default=1, help="multi-start: number of vmapped initial guesses (default 1)")
    t.add_argument("--smoothing", default="0:0", help="ε annealed FROM:TO, e.g. 1e-2:1e-4 (default 0:0, exact-mode gradients)")
    t.add_argument("--bounds", action="append", default=[], metavar="KEY=LO:HI", help="bounds on a tuned key (repeatable)")
    t.add_argument("--weights", default="", help="cost weights, e.g. e=1,ec=1,pos=1,u=0 (the defaults)")
    t.add_argument("--robust", type=int, default=0, metavar="N", help="optimise over N perturbed plants (mass ±20%%, inertias ±30%%, C1 in [0, 1])")
    t.add_argument("--risk", choices=("mean", "cvar"), default="mean", help="robust aggregate (default mean)")
    t.add_argument("--seed", type=int, default=0, help="seed of the multi-start guesses and the robust plants")


def _add_robustness(sub) -> None:
    r = sub.add_parser("robustness", help="Monte Carlo over perturbed plants, disturbances and noise for every mechanism")
    _common(r)
    r.add_argument("--samples", type=int, default=1000, help="Monte Carlo samples per mechanism (default 1000)")
    r.add_argument("--perturb", action="append", default=[], metavar="KEY=SPEC", help="e.g. mass=±20%%, ix=+-30%%, c1=uniform:0:1, disturbance.force[0]=uniform:0:2 (repeatable)")
    r.add_argument("--disturbance", metavar="KIND", help="disturbance kind, e.g. constant, step, sinusoid, gust, turbulence (its numbers via --set disturbance.*)")
    r.add_argument("--noise", metavar="KIND", help="sensor noise kind, e.g. gaussian (its numbers via --set noise.*)")
    r.add_argument("--mechanisms", default=None, help="comma-separated registered names (default: every registered mechanism)")
    r.add_argument("--bound", type=float, default=1.0, help="RMS position error [m] a stable run must stay within (default 1.0; the paper preset starts 2 m off the circle)")
    r.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--resume", action="store_true", help="continue an interrupted study in --out")
    r.add_argument("--chunk", type=int, default=None, help="members per compiled call")
    r.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_config(sub) -> None:
    c = sub.add_parser("config", help="print the fully resolved configuration as TOML")
    _common(c)
    c.add_argument("--mechanism", metavar="NAME", help="adjustment mechanism, a registered name (applied before --set)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="quadjax", description="Adaptive robust quadrotor control, simulated in JAX.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    for add in (_add_simulate, _add_paper, _add_sweep, _add_tune, _add_robustness, _add_config):
        add(sub)
    return ap


def _warning_printer(original):
    """A ``warnings.showwarning`` that prints each quadjax warning once, as one line."""
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        if not issubclass(category, QuadjaxDeprecationWarning):
            return original(message, category, filename, lineno, file, line)
        text = " ".join(str(message).split())
        if text not in seen:
            seen.add(text)
            print(f"quadjax: warning: {text}", file=sys.stderr, flush=True)

    return show


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("always", QuadjaxDeprecationWarning)
        warnings.showwarning = _warning_printer(warnings.showwarning)
        try:
            return COMMANDS[args.cmd](args)
        except ConfigError as exc:
            print(f"quadjax: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("quadjax: interrupted", file=sys.stderr)
            return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
