"""The twin's configuration: typed, validated, loaded from TOML.

The schema (:mod:`twin.config.schema`: one frozen dataclass per table, with units,
defaults and bounds) and its loading (:mod:`twin.config.load`: files, overlays,
``extends``, checks that name the file and key) are re-exported here.
"""

from twin.config.load import (MAX_CONFIG_BYTES, MAX_EXTENDS, RETIRED_KEYS, Source, check_fits_cell, config_cell,
                              config_from_dict, config_to_dict, config_to_toml, load_config, motion_params)
from twin.config.schema import (CONFIGS, DAYS, DEFAULT_CONFIG, MAX_ACTIONS, PAPER_CONFIG, REALISTIC_CONFIG, SHIFT_BY,
                                ENERGY_BOOKING,
                                SHIFTS, WEEKDAYS, CostConfig, DQNConfig, EnergyConfig, FeedbackConfig, HumanConfig,
                                HumanMotion, LineConfig, LogConfig, Operator, ProcessConfig, RecoveryFatigue, RLConfig,
                                RobotConfig, SafetyConfig, ShiftConfig, TwinConfig)
from twin.errors import SEED_MAX

__all__ = [
    "WEEKDAYS", "DAYS", "SHIFTS", "Operator", "ShiftConfig", "LineConfig", "RobotConfig", "RecoveryFatigue",
    "HumanConfig", "HumanMotion",
    "FeedbackConfig", "RLConfig", "DQNConfig", "EnergyConfig", "ProcessConfig", "SafetyConfig", "CostConfig",
    "LogConfig", "SHIFT_BY", "ENERGY_BOOKING", "TwinConfig", "MAX_ACTIONS", "DEFAULT_CONFIG", "PAPER_CONFIG", "REALISTIC_CONFIG", "CONFIGS", "SEED_MAX",
    "Source", "load_config", "config_from_dict", "config_to_dict", "config_to_toml", "check_fits_cell",
    "config_cell", "motion_params", "RETIRED_KEYS", "MAX_EXTENDS", "MAX_CONFIG_BYTES",
]
