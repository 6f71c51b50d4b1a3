"""Command line: ``quadjax simulate | paper | sweep | tune | robustness | sensitivity | compare | boundaries | config``.

Every bad input is one ``quadjax: error: KEY = VALUE: what is allowed`` line on stderr and
exit status 2, before anything is compiled or written: option values are checked by the
parser's types below, names (mechanisms, models, disturbance and noise kinds) against the
registry when a command runs (so a mechanism registered by the caller is accepted), and
``--out`` before any computation (``_outdir``).  Ctrl-C prints ``quadjax: interrupted``
and exits 130, leaving the previous output directory or the new complete one.  0.1.0
keys still load; each translation warning is printed once, as one ``quadjax: warning:``
line.  The commands are in ``_commands`` and ``_commands_study``.

Plugins: before a command reads its config, every entry point of group ``quadjax.plugins``
is loaded (a module, whose ``register(...)`` calls run on import, or a function of no
arguments, called), then each ``--plugin MODULE`` (repeatable, any command) is imported; so
a mechanism, model, trajectory, ... registered there is a name the command accepts.  A
plugin that fails to load is one error line naming it.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.metadata
import inspect
import math
import os
import re
import signal
import sys
import threading
import warnings

from ..config._advice import QuadjaxInertSettingWarning
from ..config._legacy import QuadjaxDeprecationWarning
from ..config._memory import budget_override
from ..core._errors import ConfigError
from ..parallel import setup_devices
from ..viz._figures import FORMATS, use_agg_unless_chosen
from ._commands import cmd_config, cmd_paper, cmd_simulate
from ._commands_boundaries import cmd_boundaries
from ._commands_compare import cmd_compare
from ._commands_sensitivity import cmd_sensitivity
from ._commands_study import cmd_robustness, cmd_sweep, cmd_tune
from ._outdir import check_interrupt, interrupt_guard
from ._rerun import cmd_rerun

__all__ = [
    "main",
    "build_parser",
    "COMMANDS",
    "UsageError",
    "MAX_BATCH",
    "MAX_CHUNK",
    "PLUGIN_GROUP",
    "PluginError",
    "load_plugins",
]

COMMANDS = {
    "simulate": cmd_simulate,
    "paper": cmd_paper,
    "sweep": cmd_sweep,
    "tune": cmd_tune,
    "robustness": cmd_robustness,
    "sensitivity": cmd_sensitivity,
    "compare": cmd_compare,
    "boundaries": cmd_boundaries,
    "config": cmd_config,
    "rerun": cmd_rerun,
}
MAX_BATCH = 10**5  # --starts, --robust: vmapped lanes of a gradient run
MAX_CHUNK = 2**16  # members per compiled call
MAX_STEPS = 10**6  # tuning steps


class UsageError(Exception):
    """A command-line syntax error (unknown option, missing or malformed value)."""


class PluginError(Exception):
    """A plugin that could not be loaded: ``(message, exit status)``."""


PLUGIN_GROUP = "quadjax.plugins"  # the entry-point group an installed package registers its variants in


def load_plugins(modules=()) -> None:
    """Load every entry point of group ``quadjax.plugins`` (a module is imported; a function
    of no arguments is called), then import each of ``modules`` (``--plugin``).  A failure
    is a ``PluginError`` naming the plugin: status 1 for an installed entry point (the
    environment), 2 for a ``--plugin`` module (the command line)."""
    for ep in importlib.metadata.entry_points(group=PLUGIN_GROUP):
        try:
            obj = ep.load()
            if inspect.isfunction(obj):
                obj()
        except Exception as exc:  # noqa: BLE001  (whatever the plugin raised: one line naming it)
            raise PluginError(
                f"plugin entry point {ep.name} = {ep.value} (group {PLUGIN_GROUP}) failed to load: "
                f"{type(exc).__name__}: {exc}",
                1,
            ) from None
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception as exc:  # noqa: BLE001
            raise PluginError(f"--plugin = {name!r}: cannot import it: {type(exc).__name__}: {exc}", 2) from None


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _bad(text, allowed: str):
    return argparse.ArgumentTypeError(f"= {text!r}: {allowed}")


def integer(lo: int, hi: int):
    """An argparse type: an integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise _bad(text, f"must be an integer in [{lo}, {hi}]") from None
        if not lo <= v <= hi:
            raise _bad(text, f"must be an integer in [{lo}, {hi}]")
        return v

    return parse


def positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise _bad(text, "must be a finite number > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise _bad(text, "must be a finite number > 0")
    return v


def one_of(*choices: str):
    def parse(text: str) -> str:
        if text not in choices:
            raise _bad(text, "must be one of " + ", ".join(map(repr, choices)))
        return text

    return parse


SEED = integer(0, 2**32 - 1)


def byte_size(text: str) -> float:
    """An argparse type: a memory size (``8e9``, ``16G``, ``512MiB``) in bytes."""
    from ..config._memory import parse_bytes

    try:
        return parse_bytes(text, "--memory-budget")
    except ConfigError as exc:
        raise _bad(text, exc.allowed) from None


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", help="TOML experiment file (default: the paper preset)")
    p.add_argument(
        "--preset",
        default=None,
        help="base preset: paper, os4 or paper-tuned (default: the file's `preset`, else paper)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one key, e.g. --set sim.dt=0.002 or --set mechanism.alpha_p=0.01 (repeatable)",
    )
    p.add_argument(
        "--model", metavar="NAME", help="plant model, a registered name such as reduced or full (sets model)"
    )
    p.add_argument("--x64", action="store_true", help="compute in float64 (default float32)")


def _figure_format(p) -> None:
    p.add_argument(
        "--format", type=one_of(*FORMATS), default="png", help="figure file format: png (default), or vector pdf, svg"
    )


def _staged_command(sub, name: str, text: str, out_default: str | None = None):
    """A command with the common config options, a figure format and an ``--out`` that is
    replaced as a whole when the run is complete."""
    p = sub.add_parser(name, help=text)
    _common(p)
    where = f" (default: ./{out_default})" if out_default else ""
    p.add_argument(
        "--out",
        required=out_default is None,
        default=out_default,
        help=f"output directory{where}; replaced as a whole when the run is complete",
    )
    _figure_format(p)
    return p


def _add_simulate(sub) -> None:
    s = _staged_command(
        sub, "simulate", "run one closed-loop simulation and write run.npz, metrics.json, config.toml and figures"
    )
    s.add_argument(
        "--mechanism",
        metavar="NAME",
        help="adjustment mechanism, a registered name such as mit_sm (applied before --set)",
    )
    s.add_argument("--no-plots", action="store_true", help="skip the figures")


def _add_paper(sub) -> None:
    _staged_command(
        sub,
        "paper",
        "the main job: every registered mechanism on the paper preset, Tables 1-3 and Figs 4-26",
        "quadjax-paper",
    )


def dask_address(text: str) -> str:
    """An argparse type: a ``--dask`` value (``local:N``, ``tcp://HOST:PORT``, a scheduler
    file), checked for its form only (nothing is contacted)."""
    from ..studies._dask import parse_dask

    try:
        parse_dask(text)
    except ConfigError as exc:
        raise _bad(text, str(exc).split(": ", 1)[-1]) from None
    return text


def _dask_option(p) -> None:
    p.add_argument(
        "--dask",
        type=dask_address,
        default=None,
        metavar="ADDRESS",
        help="run the chunks as Dask tasks: local:N (N worker processes here), tcp://HOST:PORT or a "
        "scheduler file of a running cluster (needs quadjax[dask]; docs/cluster.md)",
    )


def _add_sweep(sub) -> None:
    w = sub.add_parser(
        "sweep",
        help="sweep thousands of settings (vmapped, chunked, resumable); writes results.csv, manifest.json and plots",
    )
    w.add_argument("spec", help="sweep spec TOML (base config, mechanisms, swept keys with ranges)")
    w.add_argument("--out", required=True, help="output directory")
    w.add_argument("--resume", action="store_true", help="continue an interrupted sweep in --out")
    w.add_argument(
        "--chunk",
        type=integer(1, MAX_CHUNK),
        default=None,
        help="members per compiled call (default: from a memory budget)",
    )
    w.add_argument(
        "--index",
        default=None,
        help="index for the plots and the best-members table (default l2_e_pitch; "
        "pos_rms_total when the reference model is swept: L2[e] rewards a slow reference model; "
        "fail_time ranks the latest failure best; smaller is better for every other index)",
    )
    w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a base-config key")
    w.add_argument("--x64", action="store_true", help="compute in float64")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    _dask_option(w)
    _figure_format(w)


def _add_tune(sub) -> None:
    t = sub.add_parser(
        "tune",
        help="gradient-based tuning of mechanism / reference-model parameters (optax); writes the tuned config.toml",
    )
    _common(t)
    t.add_argument(
        "--mechanism", metavar="NAME", help="adjustment mechanism to tune, a registered name (applied before --set)"
    )
    t.add_argument(
        "--params",
        required=True,
        help="comma-separated: gamma, beta, alpha, lambda, zeta, omega_n, k_theta, kp0, kd0, or dotted keys",
    )
    t.add_argument("--steps", type=integer(1, MAX_STEPS), default=50, help="optimizer steps (default 50)")
    t.add_argument("--out", required=True, help="output directory (replaced as a whole when complete)")
    t.add_argument("--lr", type=positive, default=0.2, help="Adam learning rate in log-parameter units (default 0.2)")
    t.add_argument(
        "--starts",
        type=integer(1, MAX_BATCH),
        default=1,
        help="multi-start: number of vmapped initial guesses (default 1)",
    )
    t.add_argument(
        "--smoothing", default="0:0", help="ε annealed FROM:TO, e.g. 1e-2:1e-4 (default 0:0, exact-mode gradients)"
    )
    t.add_argument(
        "--bounds", action="append", default=[], metavar="KEY=LO:HI", help="bounds on a tuned key (repeatable)"
    )
    t.add_argument("--weights", default="", help="cost weights, e.g. e=1,ec=1,pos=1,u=0 (the defaults)")
    t.add_argument(
        "--robust",
        type=integer(0, MAX_BATCH),
        default=0,
        metavar="N",
        help="optimise over N perturbed plants (inertias ±30%%, arm, b, d ±10%%, C1 in [0, 1]; "
        "mass ±20%% where the model reads it)",
    )
    t.add_argument(
        "--risk", type=one_of("mean", "cvar"), default="mean", help="robust aggregate: mean or cvar (default mean)"
    )
    t.add_argument(
        "--seed", type=SEED, default=0, help="seed of the multi-start guesses and the robust plants, in [0, 2**32)"
    )
    _figure_format(t)


def _add_robustness(sub) -> None:
    r = sub.add_parser(
        "robustness", help="Monte Carlo over perturbed plants, disturbances and noise for every mechanism"
    )
    _common(r)
    r.add_argument(
        "--samples", type=integer(1, 2**24), default=1000, help="Monte Carlo samples per mechanism (default 1000)"
    )
    r.add_argument(
        "--perturb",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        help="e.g. mass=±20%%, ix=+-30%%, c1=uniform:0:1, disturbance.force[0]=uniform:0:2, vehicle=published "
        "(each published range of the vehicle preset, docs/vehicles.md; vehicle=published:NAME names it) (repeatable; "
        "default without a random disturbance or noise: inertias ±30%%, arm, b, d ±10%%, C1 in [0, 1], "
        "mass ±20%% where the model reads it)",
    )
    r.add_argument(
        "--disturbance",
        metavar="KIND",
        help="disturbance kind, e.g. constant, step, sinusoid, gust, turbulence (its numbers via --set disturbance.*)",
    )
    r.add_argument("--noise", metavar="KIND", help="sensor noise kind, e.g. gaussian (its numbers via --set noise.*)")
    r.add_argument(
        "--mechanisms", default=None, help="comma-separated registered names (default: every registered mechanism)"
    )
    r.add_argument(
        "--bound",
        type=positive,
        default=1.0,
        help="RMS position error [m] a stable run must stay within (default 1.0; the paper preset starts 2 m off "
        "the circle)",
    )
    r.add_argument("--seed", type=SEED, default=0, help="seed of the samples, in [0, 2**32) (default 0)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--resume", action="store_true", help="continue an interrupted study in --out")
    r.add_argument("--chunk", type=integer(1, MAX_CHUNK), default=None, help="members per compiled call")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    _dask_option(r)
    _figure_format(r)


def _add_compare(sub) -> None:
    c = sub.add_parser(
        "compare",
        help="controllers x scenarios x seeds: paired differences with bootstrap intervals, a sign-flip test "
        "and verdicts; writes compare.md, compare.csv and figures",
    )
    c.add_argument(
        "spec", help="compare spec TOML ([arms.NAME] tables of overrides, scenarios, seeds; docs/compare.md)"
    )
    c.add_argument("--out", required=True, help="output directory; replaced as a whole when the study is complete")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a base-config key")
    c.add_argument("--x64", action="store_true", help="compute in float64")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.add_argument("--no-plots", action="store_true", help="skip the figures (figures/: strip and forest plots)")


def _add_boundaries(sub) -> None:
    c = sub.add_parser(
        "boundaries",
        help="the failure boundary of every arm on every vehicle in one key (e.g. the delay margins), by "
        "bisection confirmed by a batch; writes boundaries.md, boundaries.json and a figure",
    )
    c.add_argument("spec", help="boundaries spec TOML (key, low, high, [arms.NAME] tables, vehicles; docs/compare.md)")
    c.add_argument("--out", required=True, help="output directory; replaced as a whole when the study is complete")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a base-config key")
    c.add_argument("--x64", action="store_true", help="compute in float64")
    c.add_argument("--quiet", action="store_true", help="no progress lines")
    c.add_argument("--no-plots", action="store_true", help="skip the figure")


def _add_sensitivity(sub) -> None:
    e = sub.add_parser(
        "sensitivity",
        help="elasticities and Sobol' indices of the L2 indices w.r.t. the tunable parameters, per mechanism",
    )
    _common(e)
    e.add_argument(
        "--mechanisms", default=None, help="comma-separated registered names (default: every registered mechanism)"
    )
    e.add_argument(
        "--params",
        default=None,
        help="comma-separated keys or aliases (default: adapt.*, reference.zeta, reference.omega_n and every "
        "positive mechanism.* number)",
    )
    e.add_argument(
        "--samples",
        type=integer(1, 2**20),
        default=256,
        help="Sobol' base samples, a power of two (default 256; samples x (params + 2) runs)",
    )
    e.add_argument(
        "--range",
        default=None,
        metavar="LO:HI",
        help="factor range of every parameter around its value (default 0.5:2, log-uniform)",
    )
    e.add_argument("--seed", type=SEED, default=0, help="seed of the Sobol' design, in [0, 2**32) (default 0)")
    e.add_argument("--out", required=True, help="output directory (replaced as a whole when complete)")
    e.add_argument("--quiet", action="store_true", help="no progress lines")
    _dask_option(e)


def _add_config(sub) -> None:
    c = sub.add_parser("config", help="print the fully resolved configuration as TOML")
    _common(c)
    c.add_argument("--mechanism", metavar="NAME", help="adjustment mechanism, a registered name (applied before --set)")


def _add_rerun(sub) -> None:
    r = sub.add_parser(
        "rerun", help="run an output directory's command again, bit for bit, from its own files (command.json)"
    )
    r.add_argument(
        "dir", metavar="DIR", help="an output directory of simulate, paper, sweep, tune, robustness or sensitivity"
    )
    r.add_argument("--out", required=True, help="output directory of the new run")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="quadjax",
        description="Adaptive robust quadrotor control, simulated in JAX.",
        epilog=f"Plugins: every entry point of group {PLUGIN_GROUP!r} is loaded before a command runs, and "
        "each command's --plugin MODULE imports MODULE, so that the variants it registers "
        "(quadjax.register) are names the command accepts.",
    )
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in (
        _add_simulate,
        _add_paper,
        _add_sweep,
        _add_tune,
        _add_robustness,
        _add_sensitivity,
        _add_compare,
        _add_boundaries,
        _add_config,
        _add_rerun,
    ):
        add(sub)
    for p in sub.choices.values():  # global: JAX CPU devices, set before anything runs
        p.add_argument(
            "--devices",
            type=int,
            default=None,
            metavar="N",
            help="JAX CPU devices to split batches over (default: $QUADJAX_DEVICES, else one per core; "
            "nothing changes on GPU/TPU)",
        )
        p.add_argument(
            "--memory-budget",
            type=byte_size,
            default=None,
            metavar="SIZE",
            help="memory a run's logs may take, e.g. 16G (default: $QUADJAX_MEMORY_BUDGET, else "
            "min(8 GiB, half the physical memory)); a larger run is refused before it starts",
        )
        p.add_argument(
            "--plugin",
            action="append",
            default=[],
            metavar="MODULE",
            help="import MODULE before the config is read, so that its quadjax.register(...) calls "
            f"take effect (repeatable; the entry points of group {PLUGIN_GROUP!r} load too)",
        )
    return ap


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def _join_negative(argv: list[str]) -> list[str]:
    """``--smoothing -1:0`` as ``--smoothing=-1:0``: argparse takes only plain negative
    numbers as values, anything else starting with ``-`` for an option."""
    out: list[str] = []
    for a in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and _NEGATIVE.match(a):
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def usage_line(message: str) -> str:
    """An argparse message as ``KEY = VALUE: what is allowed`` (or ``KEY: problem``)."""
    m = re.match(r"^unrecognized arguments: (.*)$", message)
    if m:
        return f"{m.group(1).split()[0]}: unrecognized argument (in {m.group(1)!r}); see quadjax COMMAND --help"
    m = re.match(r"^the following arguments are required: (.*)$", message)
    if m:
        return f"{m.group(1)}: required"
    m = re.match(r"^argument ([^:]+): (.*)$", message)
    if not m:
        return message
    key, rest = m.group(1).split("/")[0], m.group(2)
    choice = re.match(r"^invalid choice: (.*) \(choose from (.*)\)$", rest)
    if choice:
        return f"{key} = {choice.group(1)}: must be one of {choice.group(2)}"
    return f"{key} {rest}" if rest.startswith("= ") else f"{key}: {rest}"


def _warning_printer(original):
    """A ``warnings.showwarning`` that prints each quadjax warning once, as one line."""
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        if not issubclass(category, (QuadjaxDeprecationWarning, QuadjaxInertSettingWarning)):
            return original(message, category, filename, lineno, file, line)
        text = " ".join(str(message).split())
        if text not in seen:
            seen.add(text)
            print(f"quadjax: warning: {text}", file=sys.stderr, flush=True)

    return show


@contextlib.contextmanager
def _x64_restored():
    import jax

    before = bool(jax.config.jax_enable_x64)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", before)


def _error(text: str, status: int) -> int:
    print(f"quadjax: error: {' '.join(text.split())}", file=sys.stderr, flush=True)
    return status


def _dispatch(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(_join_negative(list(sys.argv[1:] if argv is None else argv)))
        try:  # the program (argv None) takes every core; a caller's main(argv) only an explicit --devices
            if argv is None or args.devices is not None:
                setup_devices(args.devices)
        except (ValueError, RuntimeError) as exc:
            bad_value = args.devices is not None and isinstance(exc, ValueError)
            return _error(f"--devices = {args.devices}: must be an integer >= 1" if bad_value else str(exc), 2)
        if args.command != "config":  # the commands write figures: Agg, unless the user chose a backend
            use_agg_unless_chosen()
        with warnings.catch_warnings():
            warnings.simplefilter("always", QuadjaxDeprecationWarning)
            warnings.simplefilter("always", QuadjaxInertSettingWarning)  # each printed once by the printer
            warnings.showwarning = _warning_printer(warnings.showwarning)
            load_plugins(args.plugin)  # before the command reads its config: their names are known then
            with budget_override(args.memory_budget), _x64_restored():  # a command's budget and precision end with it
                status = COMMANDS[args.command](args)
        check_interrupt()  # one swallowed on the way (see interrupt_guard)
        return status
    except UsageError as exc:
        return _error(usage_line(str(exc)), 2)
    except ConfigError as exc:
        return _error(str(exc), 2)
    except PluginError as exc:
        return _error(*exc.args)
    except KeyboardInterrupt:
        print("quadjax: interrupted", file=sys.stderr, flush=True)
        return 130
    except OSError as exc:  # the environment, not the input: a full disk, a vanished directory
        return _error(f"{exc.filename or 'output'}: {exc.strerror or exc}", 1)


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status (0, 1 environment, 2 bad input, 130 interrupted).

    ``main()`` without ``argv`` is the program (the console script, ``python -m``): once
    the command is over, a late Ctrl-C can change nothing, so it is ignored while the
    interpreter shuts down (the exit status stays the command's); after an interrupt
    the process ends at once (``os._exit``), as a compilation or computation cut short
    can leave XLA's native state unfit for the interpreter's normal teardown."""
    program = argv is None and threading.current_thread() is threading.main_thread()
    try:
        with interrupt_guard() if program else contextlib.nullcontext():
            status = _dispatch(argv)
    except KeyboardInterrupt:  # a second Ctrl-C while the first was being reported
        status = 130
    if program:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if status == 130:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(130)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
