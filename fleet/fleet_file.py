"""Reading a fleet file: YAML with positions → validated :class:`fleet.config.FleetConfig`, or every problem with
its file, line and path (and nothing starts). Used by the launcher and the CLI; the world process itself reads the
resolved configuration the launcher writes (JSON), see :func:`load_resolved`.
"""

from __future__ import annotations

import json
from pathlib import Path

from fleet.config import FleetConfig, check
from interfaces.config_source import ConfigError, ConfigSource
from interfaces.config_source import load as load_yaml


def from_source(source: ConfigSource, data=None, prefix: tuple = ()) -> FleetConfig:
    """Validate a parsed document (or the sub-tree ``data`` at ``prefix``, for fleets inlined in a mission)."""
    data = source.data if data is None else data
    if not isinstance(data, dict):
        raise ConfigError([source.problem(prefix, "expected a mapping with 'vehicles' and 'world'")])
    try:
        cfg = FleetConfig.model_validate(data)
    except Exception as exc:  # pydantic.ValidationError
        raise ConfigError(source.problems_from(exc, prefix)) from None
    problems = [source.problem(prefix + path, message) for path, message in check(cfg)]
    if problems:
        raise ConfigError(problems)
    return cfg


def load(path: str | Path) -> FleetConfig:
    return from_source(load_yaml(path))


def write_resolved(cfg: FleetConfig, path: Path) -> None:
    path.write_text(json.dumps(cfg.model_dump(mode="json"), indent=1))


def load_resolved(path: Path) -> FleetConfig:
    return FleetConfig.model_validate_json(Path(path).read_text())
