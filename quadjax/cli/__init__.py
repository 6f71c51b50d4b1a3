"""The command line (``quadjax simulate | paper | sweep | tune | robustness | sensitivity | config | rerun``).

``main`` / ``build_parser`` live in ``_cli``, which is loaded on first use so that
``python -m quadjax.cli._cli`` runs a fresh module.  The sensitivity report's markdown and
figure (``sensitivity_markdown``, ``plot_sensitivity``) are what ``quadjax sensitivity`` writes.
"""

from ._commands_sensitivity import plot_sensitivity, sensitivity_markdown

_CLI = ("main", "build_parser", "COMMANDS", "UsageError")

__all__ = [*_CLI, "sensitivity_markdown", "plot_sensitivity"]


def __getattr__(name: str):
    if name in _CLI:
        from . import _cli

        return getattr(_cli, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
