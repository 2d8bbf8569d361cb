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
# Tests that start processes on ports of their own (free ones, never the lab's), or fly the lab in one process (no
# socket, fleet.in_process): `e2e`, but free to run beside the lab tests on the other worker — which would otherwise
# sit idle once the unit tests are done.
OWN_PORT_TESTS = (
    "tests/vehicle_fw/test_signing.py",
    "tests/fleet/test_aggressive_climb.py",
    "tests/fleet/test_in_process.py",
    "tests/fleet/test_view_spawn.py",
    "tests/missions/test_fidelity.py",
    "tests/missions/test_campaign.py",  # its trials fly in process; Ray picks free ports of its own
    "tests/groundstation/test_closed_loop.py::test_the_cbf_keeps",
    "tests/groundstation/test_closed_loop.py::test_two_drones_carry_the_plank_with_the_centralized",
)


def pytest_collection_modifyitems(config, items):
    import pytest

    for item in items:
        if item.nodeid.startswith(OWN_PORT_TESTS):
            item.add_marker(pytest.mark.e2e)
        elif item.nodeid.startswith(LAB_TESTS):
            item.add_marker(pytest.mark.e2e)
            item.add_marker(pytest.mark.xdist_group("lab"))


def pytest_sessionstart(session):
    """Compile the firmware's numba kernels into their cache once, before any test starts firmware processes (on a
    fresh checkout several firmwares compiling at once would otherwise take most of a world's connect timeout).
    Under xdist the controller does it before it starts the workers."""
    import os

    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    from fleet.launcher import compile_firmware_kernels

    compile_firmware_kernels()
