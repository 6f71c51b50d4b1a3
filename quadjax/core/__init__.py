"""The simulator proper: the blocks of the paper's Fig. 3, the loop, integrators and metrics (pure JAX).

Read top-down, the modules follow Fig. 3: ``_trajectory`` → ``_planner`` (Eqs 8–12) →
``_reference`` (Eq 15) → ``_adaptive`` (Eqs 13, 16–21) → ``_mechanisms`` and
``_differentiator`` (Eqs 20–29) → ``_models`` and ``_dynamics`` (Eqs 1–7) →
``_integrators`` → ``_metrics``; ``_loop`` chains them into one step and ``_simulate`` scans
it (``run`` is the unchecked compiled program; the checked ``simulate`` is
``quadjax.simulate``, in the config layer).  See ``docs/model.md``.
"""

from ._adaptive import Adaptation, PaperRegressor, TextbookRegressor
from ._baselines import FirmwarePID, Geometric
from ._controllers import AdaptivePD, AdaptivePDState, Command, ControlInfo, Observation, info
from ._differentiator import Levant1, Levant2
from ._disturbance import (
    ConstantDisturbance,
    GustDisturbance,
    NoDisturbance,
    NoNoise,
    SensorNoise,
    SinusoidDisturbance,
    StepDisturbance,
    Turbulence,
    turbulence_psd,
)
from ._environment import Fault, NoFault, NoWind, Wind
from ._errors import ConfigError
from ._fields import child, choice, key_leaf, leaf, pytree_dataclass, static
from ._frames import FRAMES, PLUS, Frame, X, allocation, effectiveness, mixer, register_frame
from ._indi import INDI, INDIState
from ._integrators import RK4, Euler
from ._l1 import L1Geometric, L1State
from ._loop import Record, State
from ._mechanisms import MIT, MITHOSM, MITSM, MITTwisting
from ._metrics import BUILTIN as BUILTIN_METRICS
from ._metrics import (
    FAIL_REASONS,
    Field,
    L2CommandError,
    L2Error,
    L2Input,
    MaxAngle,
    Metrics,
    PositionRMS,
    Sample,
    Saturation,
    default_metrics,
    index_fields,
    metric_columns,
    metrics_table,
)
from ._models import Full, Reduced
from ._planner import Planner
from ._reference import Reference
from ._registry import FAMILIES, lookup, name_of, names, register, unregister
from ._simulate import Checkpoint, Log, Result, float_dtype, rollout, run, step_state
from ._smoothing import Exact, Smooth
from ._trajectory import Circle, Custom, Helix, Hover, Lemniscate, MinSnap, TrajectoryPoint, Waypoints
from ._vehicle import Quad, c2, hover_speed

__all__ = [
    # records of your own and the registry
    "pytree_dataclass",
    "leaf",
    "static",
    "child",
    "choice",
    "key_leaf",
    "FAMILIES",
    "register",
    "unregister",
    "lookup",
    "names",
    "name_of",
    "ConfigError",
    # the blocks (Fig. 3) and their variants
    "Circle",
    "Hover",
    "Lemniscate",
    "Helix",
    "Waypoints",
    "MinSnap",
    "Custom",
    "TrajectoryPoint",
    "Planner",
    "Reference",
    "Adaptation",
    "PaperRegressor",
    "TextbookRegressor",
    "MIT",
    "MITSM",
    "MITTwisting",
    "MITHOSM",
    "Levant1",
    "Levant2",
    "Exact",
    "Smooth",
    "Quad",
    "c2",
    "Frame",
    "FRAMES",
    "PLUS",
    "X",
    "register_frame",
    "allocation",
    "mixer",
    "effectiveness",
    "hover_speed",
    "Reduced",
    "Full",
    "Euler",
    "RK4",
    "NoDisturbance",
    "ConstantDisturbance",
    "StepDisturbance",
    "SinusoidDisturbance",
    "GustDisturbance",
    "Turbulence",
    "turbulence_psd",
    "NoNoise",
    "SensorNoise",
    "NoWind",
    "Wind",
    "NoFault",
    "Fault",
    # controllers: the top of the step (the paper's is AdaptivePD; its mechanism a variant inside)
    "AdaptivePD",
    "Geometric",
    "FirmwarePID",
    "L1Geometric",
    "L1State",
    "INDI",
    "INDIState",
    "AdaptivePDState",
    "Observation",
    "Command",
    "ControlInfo",
    "info",
    # metrics: objects with init / update / finalize and their Fields
    "Field",
    "Sample",
    "L2Error",
    "L2CommandError",
    "L2Input",
    "PositionRMS",
    "MaxAngle",
    "Saturation",
    "BUILTIN_METRICS",
    "default_metrics",
    "metric_columns",
    "index_fields",
    # the loop and its programs (unchecked: the checked entry is quadjax.simulate)
    "State",
    "Record",
    "run",
    "rollout",
    "step_state",
    "Result",
    "Log",
    "Checkpoint",
    "float_dtype",
    "Metrics",
    "metrics_table",
    "FAIL_REASONS",
]
