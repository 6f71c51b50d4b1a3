"""Config records, presets, key paths, files and the translators of older files (the edge);
the checked ``simulate`` / ``init_state`` (validation, memory check and advice before the
core's compiled program)."""

from ._advice import QuadjaxInertSettingWarning, advice, advice_markdown, disturbance_text, warn_inert
from ._config import PAPER_TUNED, PRESETS, Config, Initial, Sim, num_steps, os4, paper, paper_tuned
from ._configfile import apply_overrides, config_to_dict, config_to_toml, load_config, load_paper_configs, parse_set
from ._jsonio import dumps_strict, to_strict
from ._keys import KeyPath, field_meta, get_value, leaf_keys, parse, set_many, set_value
from ._legacy import QuadjaxDeprecationWarning
from ._memory import memory_budget
from ._provenance import provenance
from ._run import init_state, simulate
from ._validate import validate
from ._vehicles import VEHICLES, Param, Vehicle, published_ranges, vehicle_quad

__all__ = [
    "Config",
    "Sim",
    "Initial",
    "num_steps",
    "paper",
    "os4",
    "paper_tuned",
    "PAPER_TUNED",
    "PRESETS",
    "KeyPath",
    "parse",
    "get_value",
    "set_value",
    "set_many",
    "field_meta",
    "leaf_keys",
    "load_config",
    "load_paper_configs",
    "apply_overrides",
    "parse_set",
    "config_to_dict",
    "config_to_toml",
    "dumps_strict",
    "to_strict",
    "validate",
    "simulate",
    "init_state",
    "memory_budget",
    "provenance",
    "QuadjaxDeprecationWarning",
    "QuadjaxInertSettingWarning",
    "advice",
    "advice_markdown",
    "disturbance_text",
    "warn_inert",
    "VEHICLES",
    "Vehicle",
    "Param",
    "vehicle_quad",
    "published_ranges",
]
