"""`vehicle-fw --compile-only` compiles every cached numba kernel, so no firmware stalls compiling mid-flight.

A kernel left out of the warm-up is compiled by the first firmware process that reaches it; on a fresh checkout that
is a multi-second pause in the 800 Hz loop (seen in CI: three vehicles armed, went offboard and never climbed).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import vehicle_fw

PACKAGE = Path(vehicle_fw.__file__).parent


def _cached_kernels() -> set[str]:
    names = set()
    for path in PACKAGE.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef):
                for dec in node.decorator_list:
                    njit = isinstance(dec, ast.Call) and getattr(dec.func, "id", "") == "njit"
                    if njit and any(k.arg == "cache" and getattr(k.value, "value", False) for k in dec.keywords):
                        names.add(f"{path.stem}.{node.name}")
    return names


def test_compile_only_compiles_or_loads_every_cached_kernel_of_the_firmware():
    # The test session's start already ran the warm-up on the default cache (tests/conftest.py), so this run loads
    # rather than compiles; what it proves is that the warm-up reaches every kernel, whatever the cache held.
    res = subprocess.run(
        [str(Path(sys.executable).with_name("vehicle-fw")), "--compile-only"], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stdout + res.stderr
    ready = set(res.stdout.strip().rsplit(": ", 1)[1].split(", "))
    expected = _cached_kernels()
    assert len(expected) > 15
    assert expected - ready == set(), f"not reached by the warm-up: {sorted(expected - ready)}"
