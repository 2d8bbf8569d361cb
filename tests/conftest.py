"""Test-wide settings."""

from hypothesis import settings

# Timing on a shared 2-core CI machine (and numba's first compilation) makes per-example deadlines flaky;
# performance is measured by the benchmark scripts instead.
settings.register_profile("skyhook", deadline=None, max_examples=100)
settings.load_profile("skyhook")


# Tests that start processes or bind the lab's ports: marked `e2e` (`make unit` leaves them out). Under `make test`
# (pytest-xdist, `--dist loadgroup`) they run one after another on one worker, because two fleets started at the
# same instant could pick the same block of ports and real-time tests measure wall-clock timing; the in-process
# tests run on the other worker alongside them (the real-time tests are proven to hold with a busy process beside
# them).
LAB_TESTS = (
    "tests/fleet/",
    "tests/missions/",
    "tests/interfaces/test_lockstep.py",
    "tests/vehicle_fw/test_firmware_process.py",
    "tests/vehicle_fw/test_compile_warmup.py",
    "tests/groundstation/test_closed_loop.py",
    "tests/groundstation/test_drone_manager.py",
    "tests/groundstation/test_lab.py",
    "tests/groundstation/test_preflight.py",
    "tests/planning/test_problem_file.py",
)
# Tests that start processes on ports of their own (free ones, never the lab's): `e2e`, but free to run beside the
# lab tests on the other worker.
OWN_PORT_TESTS = ("tests/vehicle_fw/test_signing.py",)


def pytest_collection_modifyitems(config, items):
    import pytest

    for item in items:
        if item.nodeid.startswith(LAB_TESTS):
            item.add_marker(pytest.mark.e2e)
            item.add_marker(pytest.mark.xdist_group("lab"))
        elif item.nodeid.startswith(OWN_PORT_TESTS):
            item.add_marker(pytest.mark.e2e)


def pytest_sessionstart(session):
    """Compile the firmware's numba kernels into their cache once, before any test starts firmware processes (on a
    fresh checkout several firmwares compiling at once would otherwise take most of a world's connect timeout).
    Under xdist the controller does it before it starts the workers."""
    import os

    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    from fleet.launcher import compile_firmware_kernels

    compile_firmware_kernels()
