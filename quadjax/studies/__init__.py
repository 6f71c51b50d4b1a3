"""Studies over many runs: sweeps and their store, tuning, robustness, sensitivity, the paper
comparison, paired comparisons of controllers (``compare``)."""

from ._boundaries import BoundaryStudy, boundaries
from ._boundary import Boundary, Crossing, delay_margin, failure_boundary, level_crossing
from ._claims_compare import paper_claims
from ._compare import SCENARIOS, CompareResult, Comparison, PairedDifference, Scenario, compare, paired_difference
from ._designs import apply_row
from ._gradients import GRAD_MODES, gradient_mode, value_and_grad
from ._paper import (
    CLAIMS,
    CONVERGENCE_TOL,
    PAPER_MECHANISMS,
    PAPER_TABLES,
    convergence_time,
    metrics_dict,
    ordering_claims,
    run_paper,
    tables_markdown,
)
from ._progress import Progress
from ._robust import (
    Perturbation,
    RobustnessReport,
    default_perturbations,
    parse_perturbation,
    parse_perturbations,
    published_perturbations,
    report_markdown,
    robustness,
    sample_perturbations,
)
from ._sensitivity import elasticities, sensitivity, sobol, sobol_uniform
from ._sweep import DESIGNS, METRIC_COLUMNS, SweepParam, SweepResult, SweepSpec, design_points, load_sweep_spec, sweep
from ._tune import CostWeights, Robust, TuneResult, expand_params, tune, tuning_cost

__all__ = [
    "Boundary",
    "BoundaryStudy",
    "boundaries",
    "failure_boundary",
    "delay_margin",
    "level_crossing",
    "Crossing",
    "sweep",
    "SweepSpec",
    "SweepParam",
    "SweepResult",
    "design_points",
    "load_sweep_spec",
    "apply_row",
    "DESIGNS",
    "METRIC_COLUMNS",
    "Progress",
    "tune",
    "TuneResult",
    "CostWeights",
    "Robust",
    "expand_params",
    "tuning_cost",
    "value_and_grad",
    "gradient_mode",
    "GRAD_MODES",
    "robustness",
    "Perturbation",
    "parse_perturbation",
    "parse_perturbations",
    "published_perturbations",
    "sample_perturbations",
    "RobustnessReport",
    "report_markdown",
    "default_perturbations",
    "sensitivity",
    "elasticities",
    "sobol",
    "sobol_uniform",
    "run_paper",
    "ordering_claims",
    "tables_markdown",
    "convergence_time",
    "metrics_dict",
    "PAPER_TABLES",
    "CLAIMS",
    "PAPER_MECHANISMS",
    "CONVERGENCE_TOL",
    "compare",
    "CompareResult",
    "Comparison",
    "paired_difference",
    "PairedDifference",
    "Scenario",
    "SCENARIOS",
    "paper_claims",
]
