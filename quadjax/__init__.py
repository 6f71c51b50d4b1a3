"""quadjax: differentiable batch simulation of adaptive robust quadrotor control.

Read top-down, the modules follow the paper's Fig. 3: ``_trajectory`` → ``_planner``
(Eqs 8–12) → ``_reference`` (Eq 15) → ``_adaptive`` (Eqs 13, 16–21) → ``_mechanisms`` and
``_differentiator`` (Eqs 20–29) → ``_models`` and ``_dynamics`` (Eqs 1–7) →
``_integrators`` → ``_metrics``; ``_loop`` chains them into one step.
"""

from .core._adaptive import Adaptation, PaperRegressor, TextbookRegressor
from .config._config import PAPER_TUNED, PRESETS, Config, Initial, Sim, num_steps, os4, paper, paper_tuned
from .config._configfile import apply_overrides, config_to_dict, config_to_toml, load_config, load_paper_configs
from .core._differentiator import Levant1, Levant2
from .core._disturbance import (ConstantDisturbance, GustDisturbance, NoDisturbance, NoNoise, SensorNoise,
                           SinusoidDisturbance, StepDisturbance, Turbulence, turbulence_psd)
from .core._errors import ConfigError
from .core._fields import child, choice, key_leaf, leaf, pytree_dataclass, static
from .core._integrators import RK4, Euler
from .config._keys import field_meta, get_value, leaf_keys, set_many, set_value
from .config._legacy import QuadjaxDeprecationWarning
from .core._loop import Record, State
from .core._mechanisms import MIT, MITHOSM, MITSM, MITTwisting
from .core._metrics import Metrics
from .core._models import Full, Reduced
from .core._planner import Planner
from .core._reference import Reference
from .core._registry import FAMILIES, register, unregister
from .core._simulate import Checkpoint, Log, Result, float_dtype, rollout, step_state
from .config._run import init_state, simulate
from .core._smoothing import Exact, Smooth
from .core._trajectory import Circle, Custom, Helix, Hover, Lemniscate, TrajectoryPoint, Waypoints
from .config._validate import validate
from .core._vehicle import Quad, c2, hover_speed

from ._version import __version__

__all__ = [
    # configuration
    "Config", "Sim", "Initial", "num_steps", "paper", "os4", "paper_tuned", "PAPER_TUNED", "PRESETS",
    "load_config", "load_paper_configs", "apply_overrides", "config_to_dict", "config_to_toml", "validate",
    "get_value", "set_value", "set_many", "field_meta", "leaf_keys", "ConfigError", "QuadjaxDeprecationWarning",
    "FAMILIES", "register", "unregister",
    # records of your own (a new mechanism, trajectory, ...): numbers are leaves, choices static
    "pytree_dataclass", "leaf", "static", "child", "choice", "key_leaf",
    # blocks and their variants (Fig. 3)
    "Circle", "Hover", "Lemniscate", "Helix", "Waypoints", "Custom", "TrajectoryPoint",
    "Planner", "Reference", "Adaptation", "PaperRegressor", "TextbookRegressor",
    "MIT", "MITSM", "MITTwisting", "MITHOSM", "Levant1", "Levant2",
    "Quad", "c2", "hover_speed", "Reduced", "Full", "Euler", "RK4", "Exact", "Smooth",
    "NoDisturbance", "ConstantDisturbance", "StepDisturbance", "SinusoidDisturbance", "GustDisturbance",
    "Turbulence", "turbulence_psd", "NoNoise", "SensorNoise",
    # running
    "simulate", "rollout", "init_state", "step_state", "State", "Record", "Result", "Log", "Metrics",
    "Checkpoint", "float_dtype",
    "__version__",
]

from .studies import claimsearch

from . import viz
plot = viz  # the 0.2 name of the plotting namespace
from .config._advice import QuadjaxInertSettingWarning, advice
from .studies._designs import apply_row
from .parallel import BLOCK, LANE, available_cores, batch_sharding, batched, device_count, padded_size, run_batch, setup_devices, shard_batch, use_all_cores
from .studies._gradients import GRAD_MODES, gradient_mode, value_and_grad
from .config._jsonio import dumps_strict
from .core._metrics import FAIL_REASONS, metrics_table
from .cli._commands_sensitivity import plot_sensitivity, sensitivity_markdown
from .studies._progress import Progress
from .studies._robust import default_perturbations
from .studies._sensitivity import elasticities, sensitivity, sobol, sobol_uniform
from .config._advice import advice_markdown, disturbance_text, warn_inert
from .studies._paper import CLAIMS, PAPER_TABLES, convergence_time, metrics_dict, ordering_claims, run_paper, tables_markdown
from .viz._plots import plot_paper, plot_robustness, plot_run, plot_sweep, plot_tune
from .studies._robust import Perturbation, RobustnessReport, parse_perturbation, report_markdown, robustness, sample_perturbations
from .studies._sweep import DESIGNS, METRIC_COLUMNS, SweepParam, SweepResult, SweepSpec, design_points, load_sweep_spec, sweep
from .studies._tune import ALIASES, CostWeights, Robust, TuneResult, expand_params, tune, tuning_cost

__all__ += [
    "run_paper", "ordering_claims", "tables_markdown", "convergence_time", "metrics_dict", "PAPER_TABLES", "CLAIMS",
    "plot_run", "plot_paper", "plot_sweep", "plot_tune", "plot_robustness",
    "sweep", "SweepSpec", "SweepParam", "SweepResult", "design_points", "load_sweep_spec", "apply_row", "DESIGNS",
    "METRIC_COLUMNS",
    "tune", "TuneResult", "CostWeights", "Robust", "expand_params", "tuning_cost", "ALIASES",
    "robustness", "Perturbation", "parse_perturbation", "sample_perturbations", "RobustnessReport", "report_markdown",
    # the researcher's loop: tables, strict JSON, advice, sensitivity, figures
    "metrics_table", "FAIL_REASONS", "dumps_strict", "advice", "QuadjaxInertSettingWarning",
    "elasticities", "sobol", "sobol_uniform", "sensitivity", "sensitivity_markdown", "plot_sensitivity", "plot",
    "claimsearch", "warn_inert", "disturbance_text", "advice_markdown", "default_perturbations", "Progress",
    # the whole machine
    "use_all_cores", "setup_devices", "available_cores", "device_count", "padded_size", "batch_sharding",
    "shard_batch", "run_batch", "batched", "BLOCK", "LANE", "value_and_grad", "gradient_mode", "GRAD_MODES",
]
