"""quadjax: differentiable batch simulation of adaptive robust quadrotor control.

The top level holds what a researcher names every day: configs and presets, key paths and
files, the blocks of the paper's Fig. 3 and their variants, ``simulate`` and its results,
the studies' entry points, the registry and the records of your own.  Everything else is
in the layers' own namespaces, in import order:

* ``quadjax.core`` — the simulator proper (pure JAX): every block, the loop, ``run`` (the
  unchecked compiled program), integrators and metrics;
* ``quadjax.config`` — records, presets, key paths, files, validation, advice, strict JSON,
  the checked ``simulate`` / ``init_state``;
* ``quadjax.parallel`` — devices and sharded batches;
* ``quadjax.studies`` — sweeps, tuning, robustness, sensitivity, the paper comparison;
* ``quadjax.viz`` (alias ``quadjax.plot``) — figures, the only place matplotlib is imported;
* ``quadjax.cli`` — the command line.
"""

import sys as _sys

from . import cli, config, core, parallel, studies, viz  # noqa: F401  (the layers' namespaces: qj.core, qj.config, ...)
from ._version import __version__
from .config import (
    PRESETS,
    Config,
    Initial,
    QuadjaxDeprecationWarning,
    QuadjaxInertSettingWarning,
    Sim,
    apply_overrides,
    config_to_toml,
    get_value,
    load_config,
    os4,
    paper,
    paper_tuned,
    set_many,
    set_value,
    simulate,
)
from .core import (
    FAMILIES,
    MIT,
    MITHOSM,
    MITSM,
    AdaptivePD,
    Circle,
    ConfigError,
    ConstantDisturbance,
    Custom,
    Exact,
    Field,
    Full,
    GustDisturbance,
    Helix,
    Hover,
    Lemniscate,
    Metrics,
    MITTwisting,
    Quad,
    Reduced,
    Result,
    SensorNoise,
    SinusoidDisturbance,
    Smooth,
    StepDisturbance,
    Turbulence,
    Waypoints,
    leaf,
    metrics_table,
    pytree_dataclass,
    register,
    rollout,
    static,
    unregister,
)
from .studies import SweepParam, SweepSpec, compare, robustness, run_paper, sensitivity, sweep, tune

plot = viz  # the 0.2 name of the plotting namespace: ``qj.plot`` and ``import quadjax.plot`` both work
_sys.modules[__name__ + ".plot"] = viz

__all__ = [
    # configuration: records, presets, key paths, files
    "Config",
    "Sim",
    "Initial",
    "paper",
    "os4",
    "paper_tuned",
    "PRESETS",
    "get_value",
    "set_value",
    "set_many",
    "load_config",
    "config_to_toml",
    "apply_overrides",
    # the blocks (Fig. 3) a config holds
    "Hover",
    "Circle",
    "Lemniscate",
    "Helix",
    "Waypoints",
    "Custom",
    "MIT",
    "MITSM",
    "MITTwisting",
    "MITHOSM",
    "Exact",
    "Smooth",
    "Quad",
    "Reduced",
    "Full",
    "AdaptivePD",
    "ConstantDisturbance",
    "StepDisturbance",
    "SinusoidDisturbance",
    "GustDisturbance",
    "Turbulence",
    "SensorNoise",
    # running
    "simulate",
    "rollout",
    "Result",
    "Metrics",
    "Field",
    "metrics_table",
    # studies
    "sweep",
    "SweepSpec",
    "SweepParam",
    "tune",
    "robustness",
    "sensitivity",
    "run_paper",
    "compare",
    # extending: the registry and records of your own (numbers are leaves, choices static)
    "FAMILIES",
    "register",
    "unregister",
    "pytree_dataclass",
    "leaf",
    "static",
    # errors and warnings
    "ConfigError",
    "QuadjaxDeprecationWarning",
    "QuadjaxInertSettingWarning",
    "__version__",
]
