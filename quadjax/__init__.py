"""quadjax: differentiable batch simulation of adaptive robust quadrotor control."""

from ._config import PAPER_TUNED, PRESETS, Config, os4, paper, paper_tuned
from ._params import (
    HOSM,
    INTEGRATORS,
    MECHANISMS,
    MODELS,
    Adaptation,
    Differentiator1,
    Differentiator2,
    Initial,
    Planner,
    Quad,
    Reference,
    Sim,
    SlidingMode,
    Twisting,
    c2,
    hover_speed,
    num_steps,
)
from ._io import ConfigError, apply_overrides, config_to_dict, config_to_toml, load_config
from ._paper import CLAIMS, PAPER_TABLES, convergence_time, ordering_claims, run_paper, tables_markdown
from ._plots import plot_paper, plot_run
from ._simulate import Log, Metrics, Result, simulate
from ._tune import ALIASES, CostWeights, Robust, TuneResult, expand_params, tune, tuning_cost
from ._disturbance import (
    DISTURBANCES, NOISES, ConstantDisturbance, GustDisturbance, NoDisturbance, NoNoise,
    SensorNoise, SinusoidDisturbance, StepDisturbance, Turbulence, turbulence_psd,
)
from ._robust import Perturbation, RobustnessReport, parse_perturbation, robustness, sample_perturbations
from ._plots import plot_robustness, plot_sweep, plot_tune
from ._sweep import DESIGNS, SweepParam, SweepResult, SweepSpec, design_points, load_sweep_spec, sweep
from ._trajectory import TRAJECTORIES, Circle, Custom, Helix, Hover, Lemniscate, TrajectoryPoint, Waypoints

__version__ = "0.1.0"

__all__ = [
    "Config", "paper", "os4", "paper_tuned", "PAPER_TUNED", "PRESETS",
    "Quad", "Reference", "Adaptation", "SlidingMode", "Twisting", "HOSM",
    "Differentiator1", "Differentiator2", "Planner", "Initial", "Sim",
    "MECHANISMS", "MODELS", "INTEGRATORS", "c2", "hover_speed", "num_steps",
    "simulate", "Result", "Metrics", "Log",
    "ConfigError", "load_config", "apply_overrides", "config_to_dict", "config_to_toml",
    "run_paper", "ordering_claims", "tables_markdown", "convergence_time", "PAPER_TABLES", "CLAIMS",
    "plot_run", "plot_paper",
    "tune", "TuneResult", "CostWeights", "Robust", "expand_params", "tuning_cost", "ALIASES",
    "DISTURBANCES", "NOISES", "NoDisturbance", "ConstantDisturbance", "StepDisturbance",
    "SinusoidDisturbance", "GustDisturbance", "Turbulence", "turbulence_psd", "NoNoise", "SensorNoise",
    "robustness", "Perturbation", "parse_perturbation", "sample_perturbations", "RobustnessReport",
    "plot_robustness", "plot_sweep", "plot_tune",
    "sweep", "SweepSpec", "SweepParam", "SweepResult", "design_points", "load_sweep_spec", "DESIGNS",
    "TRAJECTORIES", "TrajectoryPoint", "Circle", "Hover", "Lemniscate", "Helix", "Waypoints", "Custom",
    "__version__",
]
