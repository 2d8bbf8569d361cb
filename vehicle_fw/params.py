"""The firmware's parameter store; what each parameter is (name, type, unit, default, bounds) is
:mod:`interfaces.firmware_params`.

Values are loaded from an optional YAML file of overrides (``--params FILE``: a mapping NAME → value), checked
against their bounds, and persisted after every change to the run directory (``--param-file``), so a restarted
firmware comes back with what a ground station set. Default gains: docs/vehicle_fw.md explains each choice.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

import yaml

from interfaces.firmware_params import INT32, REAL32, SPEC_BY_NAME, SPECS, ParamSpec


class ParamError(ValueError):
    """A parameter file or value was rejected; the message names the file, the key and what was expected."""


class ParameterStore:
    """Current parameter values, the PARAM protocol's view of them (index, type) and their persistence."""

    def __init__(self, overrides: dict[str, float] | None = None, persist_path: Path | None = None):
        self._values: dict[str, float] = {s.name: s.default for s in SPECS}
        self._listeners: list[Callable[[str, float], None]] = []
        self.persist_path = persist_path
        if persist_path is not None and persist_path.exists():
            self._apply(load_file(persist_path), str(persist_path))
        if overrides:
            self._apply(overrides, "overrides")

    def _apply(self, values: dict[str, float], source: str) -> None:
        problems = []
        for name, value in values.items():
            spec = SPEC_BY_NAME.get(name)
            if spec is None:
                problems.append(f"{source}: unknown parameter {name!r}")
                continue
            reason = spec.check(float(value))
            if reason:
                problems.append(f"{source}: {reason}")
        if problems:
            raise ParamError("; ".join(problems))
        for name, value in values.items():
            self._values[name] = float(value)

    @staticmethod
    def names() -> list[str]:
        return [s.name for s in SPECS]

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get_int(self, name: str) -> int:
        return int(self._values[name])

    def __len__(self) -> int:
        return len(SPECS)

    def index_of(self, name: str) -> int:
        return next(i for i, s in enumerate(SPECS) if s.name == name)

    def by_index(self, index: int) -> ParamSpec:
        return SPECS[index]

    def on_change(self, callback: Callable[[str, float], None]) -> None:
        self._listeners.append(callback)

    def set(self, name: str, value: float, param_type: int | None = None) -> str | None:
        """Set a value; returns None on success or the reason it was refused (nothing changes then)."""
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            return f"unknown parameter {name!r}"
        if param_type is not None and param_type != spec.kind:
            expected = "REAL32" if spec.kind == REAL32 else "INT32"
            return f"{name} is {expected}, the request used MAVLink type {param_type}"
        reason = spec.check(float(value))
        if reason:
            return reason
        self._values[name] = float(value)
        self.save()
        for cb in self._listeners:
            cb(name, float(value))
        return None

    def items(self) -> Iterable[tuple[str, float]]:
        return ((s.name, self._values[s.name]) for s in SPECS)

    def save(self) -> None:
        """Write every value to ``persist_path`` atomically (no-op without a path)."""
        if self.persist_path is None:
            return
        self.persist_path.parent.mkdir(parents=True, exist_ok=True)
        data = {name: (int(v) if SPEC_BY_NAME[name].kind == INT32 else v) for name, v in self.items()}
        fd, tmp = tempfile.mkstemp(dir=self.persist_path.parent, prefix=self.persist_path.name, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            yaml.safe_dump(data, fh, sort_keys=False)
        os.replace(tmp, self.persist_path)


def load_file(path: Path) -> dict[str, float]:
    """Read a YAML mapping NAME → number; errors name the file, the key and what was expected."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ParamError(f"{path}: cannot read parameters: {exc}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParamError(f"{path}: expected a mapping of NAME: value, got {type(data).__name__}")
    out: dict[str, float] = {}
    problems = []
    for key, value in data.items():
        if not isinstance(key, str) or key not in SPEC_BY_NAME:
            problems.append(f"{path}: unknown parameter {key!r}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{path}: {key}: expected a number, got {value!r}")
        else:
            out[key] = float(value)
    if problems:
        raise ParamError("; ".join(problems))
    return out
