"""Configuration: TOML files validated into typed, frozen objects."""

from puppet.config.loader import default_config_path, from_dict, load
from puppet.config.model import BindingConfig, Config, DaemonConfig, DeviceConfig, OutputConfig
from puppet.config.schema import Where, opt, parse

__all__ = [
    "BindingConfig",
    "Config",
    "DaemonConfig",
    "DeviceConfig",
    "OutputConfig",
    "Where",
    "default_config_path",
    "from_dict",
    "load",
    "opt",
    "parse",
]
