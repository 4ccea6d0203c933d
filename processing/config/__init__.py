"""Configuration of one tractor, implement, sensor set and valve: the model
(:mod:`processing.config.model`) and its loading and validation
(:mod:`processing.config.load`). Everything is re-exported here."""

from __future__ import annotations

from processing.config.load import (
    build_config,
    config_from_plain,
    load_preset,
    parse_config,
    preset_names,
    preset_text,
)
from processing.config.model import (
    CHAINS,
    CHANNELS,
    CONTROL_LAWS,
    OPTIONAL_CHANNELS,
    WORK_MODES,
    ChainConfig,
    Config,
    ConfigError,
    ControlConfig,
    ImplementConfig,
    IsobusConfig,
    LinkageConfig,
    SensorConfig,
    TractorConfig,
    ValveConfig,
    WorkMode,
    as_plain,
    config_digest,
    num,
)

__all__ = [
    "CHAINS",
    "CHANNELS",
    "CONTROL_LAWS",
    "OPTIONAL_CHANNELS",
    "WORK_MODES",
    "ChainConfig",
    "Config",
    "ConfigError",
    "ControlConfig",
    "ImplementConfig",
    "IsobusConfig",
    "LinkageConfig",
    "SensorConfig",
    "TractorConfig",
    "ValveConfig",
    "WorkMode",
    "as_plain",
    "build_config",
    "config_digest",
    "config_from_plain",
    "load_preset",
    "num",
    "parse_config",
    "preset_names",
    "preset_text",
]
