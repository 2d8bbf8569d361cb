"""YAML configuration files (missions, fleet files, planning problems) with the position of every value, so each
problem is reported as ``file:line:column: path: what was expected``. Values set from the command line
(``--set safety.cbf=false``, :meth:`ConfigSource.with_overrides`) replace the file's, and a problem in one names
the flag instead of a line.

The document is read once with PyYAML's composer, which keeps the source marks; the same tree gives the plain data
(safe types only) and a map from each path (mapping keys and list indices) to its line and column. pydantic
validation errors and the semantic checks done after validation are both turned into :class:`ConfigProblem`s.
Duplicate keys, which PyYAML would silently collapse, are problems too.

Part of the contract between the processes: the ground station reads missions, labs and planning problems with it,
and the fleet reads fleet files and validates missions before it starts anything (architecture.md §3).
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pydantic
import yaml

Path_ = tuple[str | int, ...]


@dataclass(frozen=True)
class ConfigProblem:
    file: str
    line: int
    column: int
    path: str
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}:{self.column}" if self.line else self.file  # line 0: not from a file
        return f"{where}: {self.path}: {self.message}" if self.path else f"{where}: {self.message}"


class ConfigError(Exception):
    """One or more problems in a configuration file; nothing should start."""

    def __init__(self, problems: list[ConfigProblem]):
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))


@dataclass
class ConfigSource:
    """A parsed YAML document and where each of its values came from."""

    file: str
    data: Any
    positions: dict[Path_, tuple[int, int]]
    key_positions: dict[Path_, tuple[int, int]]
    overridden: dict[Path_, str] = field(default_factory=dict)  # path → the ``--set KEY=VALUE`` that set it

    def with_overrides(self, assignments: Iterable[str]) -> ConfigSource:
        """This document with ``KEY=VALUE`` assignments applied (KEY a dotted path, list indices as numbers,
        VALUE read as YAML: ``false``, ``0.5``, ``[1, 2]``); a bad assignment is a ConfigError naming it."""
        data, overridden, problems = copy.deepcopy(self.data), dict(self.overridden), []
        for text in assignments:
            key, sep, raw = text.partition("=")
            flag = f"--set {text}"
            path = tuple(int(k) if k.isdigit() else k for k in key.strip().split(".")) if key.strip() else ()
            if not sep or not path or "" in path:
                problems.append(ConfigProblem(flag, 0, 0, "", "expected KEY=VALUE, KEY a dotted path (safety.cbf)"))
                continue
            try:
                value = yaml.safe_load(raw)
            except yaml.YAMLError as exc:
                problems.append(ConfigProblem(flag, 0, 0, "", f"the value is no YAML: {exc}"))
                continue
            reason = _assign(data, path, value)
            if reason:
                problems.append(ConfigProblem(flag, 0, 0, format_path(path), reason))
                continue
            overridden[path] = flag
        if problems:
            raise ConfigError(problems)
        return ConfigSource(self.file, data, self.positions, self.key_positions, overridden)

    def locate(self, path: Iterable[str | int], key: bool = False) -> tuple[int, int]:
        """(line, column) of a path, or of its nearest existing ancestor."""
        p = tuple(path)
        if key and p in self.key_positions:
            return self.key_positions[p]
        while p and p not in self.positions:
            p = p[:-1]
        return self.positions.get(p, (1, 1))

    def problem(self, path: Iterable[str | int], message: str, key: bool = False) -> ConfigProblem:
        path = tuple(path)
        for i in range(len(path), 0, -1):
            if path[:i] in self.overridden:
                return ConfigProblem(self.overridden[path[:i]], 0, 0, format_path(path), message)
        line, col = self.locate(path, key)
        return ConfigProblem(self.file, line, col, format_path(path), message)

    def validate(self, model: type[pydantic.BaseModel], data: Any = None):
        """model.model_validate(data), with validation errors turned into located problems."""
        try:
            return model.model_validate(self.data if data is None else data)
        except pydantic.ValidationError as exc:
            raise ConfigError(self.problems_from(exc)) from None

    def problems_from(self, exc: pydantic.ValidationError, prefix: Path_ = ()) -> list[ConfigProblem]:
        problems = []
        for err in exc.errors():
            loc = prefix + tuple(x for x in err["loc"] if not (isinstance(x, str) and x.startswith("function-")))
            if err["type"] == "extra_forbidden":
                problems.append(self.problem(loc, f"unknown key {loc[-1]!r}", key=True))
                continue
            message = err["msg"]
            if err["type"] not in ("missing", "value_error", "assertion_error") and "input" in err:
                message += f" (got {_short(err['input'])})"
            problems.append(self.problem(loc, message))
        return problems


def _assign(data: Any, path: Path_, value: Any) -> str | None:
    """Set ``path`` in nested dicts and lists to ``value``, creating mappings on the way; why not, or None."""
    node = data
    for i, part in enumerate(path):
        last = i == len(path) - 1
        if isinstance(node, dict):
            if last:
                node[part] = value
                return None
            node = node.setdefault(part, {})
        elif isinstance(node, list):
            if not isinstance(part, int) or part >= len(node):
                return f"no item {part!r} in the list at {format_path(path[:i]) or 'the top'} ({len(node)} items)"
            if last:
                node[part] = value
                return None
            node = node[part]
        else:
            return f"{format_path(path[:i]) or 'the top'} is a value, not a mapping or a list"
    return None


def format_path(path: Iterable[str | int]) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def load(path: str | Path) -> ConfigSource:
    """Parse a YAML file; syntax errors and duplicate keys raise ConfigError with their positions."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError([ConfigProblem(str(path), 1, 1, "", f"cannot read: {exc.strerror or exc}")]) from None
    return loads(text, str(path))


def loads(text: str, file: str = "<string>") -> ConfigSource:
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([ConfigProblem(file, line, col, "", f"YAML syntax: {problem}")]) from None
    positions: dict[Path_, tuple[int, int]] = {}
    key_positions: dict[Path_, tuple[int, int]] = {}
    problems: list[ConfigProblem] = []
    if root is None:
        return ConfigSource(file, None, {(): (1, 1)}, {})
    data = _build(root, (), positions, key_positions, problems, file)
    if problems:
        raise ConfigError(problems)
    return ConfigSource(file, data, positions, key_positions)


def _build(node, path, positions, key_positions, problems, file):
    positions[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode):
        out = {}
        for key_node, value_node in node.value:
            key = key_node.value
            sub = (*path, key)
            key_positions[sub] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            if key in out:
                line, col = key_positions[sub]
                problems.append(ConfigProblem(file, line, col, format_path(sub), f"duplicate key {key!r}"))
                continue
            out[key] = _build(value_node, sub, positions, key_positions, problems, file)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(v, (*path, i), positions, key_positions, problems, file) for i, v in enumerate(node.value)]
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()


def add_set_option(parser, what: str = "the mission file") -> None:
    """The ``--set KEY=VALUE`` option (repeatable) of every command that reads a mission, into ``args.overrides``
    for :meth:`ConfigSource.with_overrides`."""
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help=f"set a value of {what}, e.g. --set safety.cbf=false (repeatable)")  # fmt: skip
