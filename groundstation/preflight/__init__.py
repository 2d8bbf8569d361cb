"""`groundstation check`: a preflight check of a lab (or of the lab a mission flies) before a real flight.

- :mod:`~groundstation.preflight.observations` — what was collected: plain records;
- :mod:`~groundstation.preflight.checks` — the checks, pure functions of the observations, each a
  :class:`~groundstation.preflight.checks.CheckResult` with a :class:`~groundstation.preflight.checks.Status`;
- :mod:`~groundstation.preflight.collect` — the collection edge: the lab's MAVLink links (the drone managers) and
  its zenoh mocap stream, for ``--duration`` seconds, every wait bounded;
- :mod:`~groundstation.preflight.cli` — the subcommand: the table, ``--json`` and the exit codes.

What each check measures, its limit and why: docs/preflight.md.
"""
