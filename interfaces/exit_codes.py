"""The exit codes every Skyhook command ends with, one contract across processes (``fleet run`` reads the ground
station's; ``fleet faults`` judges every process's): 0 done, 1 the mission (or the check) failed, 2 invalid input
(nothing was started or changed), 3 infrastructure (a process, a link or the mocap system lost or unreachable)."""

EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_INFRA = 0, 1, 2, 3
