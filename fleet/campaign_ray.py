"""The Ray backend of `fleet campaign` (``--backend ray [--address ADDR]``): the trials on a Ray cluster.

One actor per slot, each holding one CPU (``num_cpus=1``) and, for trials of real processes, its own block of
ports, so two trials never share either; a trial is the same ``fleet run`` the built-in backend starts, run and
judged by :func:`fleet.campaign.execute_trial` on the actor's node (its run directory and truth log stay there;
the campaign gathers the judged results). The trial's mission document travels with the call, so a node needs
only Skyhook installed at the same path as the driver (as a Ray cluster needs its environment on every node).
Without an address a local Ray starts for the campaign and stops after it; with one, the campaign connects to that
cluster (``auto``: the one ``ray start`` began on this machine) and leaves it running. Ray is an optional extra:
``pip install '.[ray]'``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from fleet import launcher


def run_on_ray(
    plan: list, command: Callable, processes: bool, cfg, jobs: int | None, address: str | None, report: Callable
) -> None:
    try:
        import ray
        from ray.util import ActorPool
    except ImportError as exc:
        raise SystemExit("fleet campaign --backend ray needs Ray: pip install '.[ray]'") from exc
    from fleet.campaign import execute_trial

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False, include_dashboard=False,
                 configure_logging=True)  # fmt: skip

    @ray.remote(num_cpus=1)
    class Slot:
        def __init__(self, offset: int | None):
            self.offset = offset

        def run(self, controller: str, k: int, path: str, text: str, cmd_of: Callable) -> dict:
            trial = Path(path)
            trial.parent.mkdir(parents=True, exist_ok=True)  # on another node the campaign's directory is new
            trial.write_text(text)
            return execute_trial(controller, k, cmd_of(trial, controller, self.offset))

    actors = []
    try:
        slots = jobs or max(1, int(ray.cluster_resources().get("CPU", 1)))
        offsets: list[int | None] = []
        for _ in range(slots):
            if processes:
                offsets.append(launcher.choose_offset(cfg, None, {o for o in offsets if o is not None}))
            else:
                offsets.append(None)
        actors = [Slot.remote(offset) for offset in offsets]
        pool = ActorPool(actors)
        items = [(c, k, str(p), Path(p).read_text()) for c, k, p in plan]
        for result in pool.map_unordered(lambda a, it: a.run.remote(*it, command), items):
            report(result)
    finally:
        for actor in actors:
            ray.kill(actor)
        if started_here:
            ray.shutdown()
