"""Replay: every command writes into its output directory what it needs to run again,
bit for bit, and ``quadjax rerun DIR --out NEW`` runs it.

``command.json`` (strict JSON) holds::

    command      the command (simulate, paper, sweep, tune, robustness, sensitivity)
    config       the file of DIR the command reads (config.toml, config_initial.toml, spec.toml)
    argv         every other option, resolved (defaults written out), as --option=value
    provenance   versions, precision, devices (quadjax.config._provenance)

The config file holds what ``--preset``, ``--set``, ``--model``, ``--mechanism``,
``--disturbance`` and ``--noise`` gave, resolved, and the precision (``[run]``), so those
options are not in ``argv``; nor are ``--out``, ``--resume``, ``--quiet`` and
``--devices`` (where, not what).  ``quadjax rerun DIR --out NEW`` is
``quadjax COMMAND DIR/CONFIG ARGV... --out NEW``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..config._jsonio import dumps_strict
from ..config._provenance import provenance
from ..core._errors import ConfigError
from ..studies._store import atomic_write

__all__ = ["COMMAND_FILE", "command_record", "write_command", "cmd_rerun", "rerun_argv"]

COMMAND_FILE = "command.json"
#: Options folded into the written config file, or that say where rather than what (a Dask
#: address is where: a rerun runs in one process unless given ``--dask`` again).
_FOLDED = frozenset(
    {
        "config",
        "spec",
        "set",
        "preset",
        "model",
        "mechanism",
        "disturbance",
        "noise",
        "x64",
        "out",
        "resume",
        "quiet",
        "devices",
        "dask",
        "help",
    }
)


def _subparser(command: str) -> argparse.ArgumentParser:
    from ._cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


def _options(args) -> list[str]:
    """The command's options other than ``_FOLDED`` as ``--option=value`` items."""
    argv: list[str] = []
    for act in _subparser(args.command)._actions:
        if not act.option_strings or act.dest in _FOLDED:
            continue
        opt, value = act.option_strings[-1], getattr(args, act.dest, None)
        if isinstance(act, argparse._StoreTrueAction):
            argv += [opt] if value else []
        elif isinstance(act, argparse._AppendAction):
            argv += [f"{opt}={v}" for v in value or []]
        elif value is not None:
            argv.append(f"{opt}={value}")
    return argv


def command_record(args, config_file: str, dtype: str, **resolved) -> dict:
    """What ``command.json`` holds for the command ``args`` ran on ``config_file``;
    ``resolved``: option values that replace the given ones (a default resolved, e.g.
    ``mechanisms``: the registered mechanisms at the time)."""
    args = argparse.Namespace(**{**vars(args), **resolved})
    return dict(command=args.command, config=config_file, argv=_options(args), provenance=provenance(dtype))


def write_command(directory: Path, args, config_file: str, dtype: str, **resolved) -> None:
    """Write ``command.json`` into ``directory`` (see ``command_record``)."""
    atomic_write(Path(directory) / COMMAND_FILE, dumps_strict(command_record(args, config_file, dtype, **resolved)))


def rerun_argv(directory, out: str) -> list[str]:
    """The command line that reruns the output ``directory`` into ``out``."""
    d = Path(directory)
    path = d / COMMAND_FILE
    try:
        rec = json.loads(path.read_text())
        argv = [rec["command"], str(d / rec["config"]), *rec["argv"]]
    except FileNotFoundError:
        raise ConfigError(
            "DIR",
            str(directory),
            f"holds no {COMMAND_FILE}: not a quadjax output directory "
            "(or one written before quadjax recorded its commands)",
        ) from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError("DIR", str(directory), f"{COMMAND_FILE} is damaged ({type(exc).__name__})") from None
    if not all(isinstance(a, str) for a in argv):
        raise ConfigError("DIR", str(directory), f"{COMMAND_FILE} is damaged (argv)")
    return [*argv, "--out", out]


def cmd_rerun(args) -> int:
    """``quadjax rerun DIR --out NEW``: the command ``DIR/command.json`` records, again."""
    from ._cli import COMMANDS, build_parser, load_plugins

    argv = rerun_argv(args.dir, args.out)
    new = build_parser().parse_args(argv)
    load_plugins(new.plugin)  # the recorded --plugin modules: the config may name what they register
    print("quadjax rerun: quadjax " + " ".join(argv), flush=True)
    return COMMANDS[new.command](new)
