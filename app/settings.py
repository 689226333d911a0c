"""Settings from the command line and from YAML files: one module that `cli`, `gui` and
`sweep` import (none of them imports another for it)."""
from __future__ import annotations

import yaml

from scenes.base import SettingError


def parse_sets(items):
    """--set key=value, the value read as YAML (so gauges=[0.3,0.9] is a list)."""
    out = {}
    for it in items or []:
        if "=" not in it:
            raise SettingError(f"--set expects key=value, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = yaml.safe_load(v)
        except yaml.YAMLError as e:
            raise SettingError(f"--set {k}: cannot read {v!r} as YAML ({e})")
    return out


def load_config(path):
    """A --config YAML file as a mapping of settings ({} for no file)."""
    if not path:
        return {}
    try:
        with open(path) as f:
            d = yaml.safe_load(f) or {}
    except OSError as e:
        raise SettingError(f"--config {path}: {e.strerror}")
    except yaml.YAMLError as e:
        raise SettingError(f"--config {path}: not valid YAML ({e})")
    if not isinstance(d, dict):
        raise SettingError(f"--config {path}: expected a mapping of settings, got {type(d).__name__}")
    return d
