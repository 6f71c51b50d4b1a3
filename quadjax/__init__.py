"""quadjax: differentiable batch simulation of adaptive robust quadrotor control.

Read top-down, the modules follow the paper's Fig. 3: ``_trajectory`` → ``_planner``
(Eqs 8–12) → ``_reference`` (Eq 15) → ``_adaptive`` (Eqs 13, 16–21) → ``_mechanisms`` and
``_differentiator`` (Eqs 20–29) → ``_models`` and ``_dynamics`` (Eqs 1–7) →
``_integrators`` → ``_metrics``; ``_loop`` chains them into one step.
"""

from ._adaptive import Adaptation, PaperRegressor, TextbookRegressor
from ._config import PAPER_TUNED, PRESETS, Config, Initial, Sim, num_steps, os4, paper, paper_tuned
from ._configfile import apply_overrides, config_to_dict, config_to_toml, load_config, load_paper_configs
from ._differentiator import Levant1, Levant2
from ._disturbance import (ConstantDisturbance, GustDisturbance, NoDisturbance, NoNoise, SensorNoise,
                           SinusoidDisturbance, StepDisturbance, Turbulence, turbulence_psd)
from ._errors import ConfigError
from ._fields import child, choice, key_leaf, leaf, pytree_dataclass, static
from ._integrators import RK4, Euler
from ._keys import field_meta, get_value, leaf_keys, set_many, set_value
from ._legacy import QuadjaxDeprecationWarning
from ._loop import Record, State
from ._mechanisms import MIT, MITHOSM, MITSM, MITTwisting
from ._metrics import Metrics
from ._models import Full, Reduced
from ._planner import Planner
from ._reference import Reference
from ._registry import FAMILIES, register, unregister
from ._simulate import Checkpoint, Log, Result, float_dtype, init_state, rollout, simulate, step_state
from ._smoothing import Exact, Smooth
from ._trajectory import Circle, Custom, Helix, Hover, Lemniscate, TrajectoryPoint, Waypoints
from ._validate import validate
from ._vehicle import Quad, c2, hover_speed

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

from . import claimsearch, plot
from ._advice import QuadjaxInertSettingWarning, advice
from ._designs import apply_row
from ._devices import BLOCK, LANE, available_cores, batch_sharding, batched, device_count, padded_size, run_batch, setup_devices, shard_batch, use_all_cores
from ._gradients import GRAD_MODES, gradient_mode, value_and_grad
from ._jsonio import dumps_strict
from ._metrics import FAIL_REASONS, metrics_table
from ._commands_sensitivity import plot_sensitivity, sensitivity_markdown
from ._progress import Progress
from ._robust import default_perturbations
from ._sensitivity import elasticities, sensitivity, sobol, sobol_uniform
from ._advice import advice_markdown, disturbance_text, warn_inert
from ._paper import CLAIMS, PAPER_TABLES, convergence_time, metrics_dict, ordering_claims, run_paper, tables_markdown
from ._plots import plot_paper, plot_robustness, plot_run, plot_sweep, plot_tune
from ._robust import Perturbation, RobustnessReport, parse_perturbation, report_markdown, robustness, sample_perturbations
from ._sweep import DESIGNS, METRIC_COLUMNS, SweepParam, SweepResult, SweepSpec, design_points, load_sweep_spec, sweep
from ._tune import ALIASES, CostWeights, Robust, TuneResult, expand_params, tune, tuning_cost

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
