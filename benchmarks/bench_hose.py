"""Cost of the flexible cable's hot paths (chapter 7), in µs or ms per call (median and 99th percentile):

- the equations of motion of §7.2 (dynamics.flexible_cable.derivative) at n = 5 and n = 10: one RK4 stage of the
  §7.5 simulations;
- the variation-based linearization (7.19)–(7.23), full and with thrust vectors as inputs: one grid point of the
  LQR's table;
- the resting hose between its holders (dynamics.flexible_cable_statics.equilibrium): one grid point of a hose
  move's reference;
- the ground station's hose law per tick (groundstation.control.hose.HoseControl.compute) and, once, the set-up a
  hose step costs before it flies (the reference table, the linearizations and the Riccati solves).

Run: `.venv/bin/python benchmarks/bench_hose.py`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.bench_dynamics import measure
from dynamics import flexible_cable as fc
from dynamics import flexible_cable_linear as fcl
from dynamics.flexible_cable_statics import equilibrium
from fleet import fleet_file
from groundstation.control import hose


def _cable_rows(n: int) -> list[tuple]:
    p = fc.CableParams(np.full(n + 1, 1.0 / (n + 1)), np.full(n, 1.0 / n), (0, n))
    end = {n: np.array([0.6, 0.0, 0.0])}
    ref = equilibrium(p, np.zeros(3), end)
    y, M = ref.state.pack(), np.zeros((2, 3))
    F = fc.thrust_vectors(ref.state, ref.f)

    def ms(fn, repeats=30, inner=3):
        return tuple(x / 1e3 for x in measure(fn, repeats, inner))

    return [
        (f"derivative, n = {n}", "µs", *measure(lambda: fc.derivative(y, ref.f, M, p), 300, 10)),
        (f"linearize (full), n = {n}", "ms", *ms(lambda: fcl.linearize(ref.state, ref.f, M, p))),
        (f"linearize (thrust vectors), n = {n}", "ms", *ms(lambda: fcl.linearize_forces(ref.state, F, p))),
        (f"equilibrium, n = {n}", "ms", *ms(lambda: equilibrium(p, np.zeros(3), end))),
    ]


def main() -> None:
    rows = _cable_rows(5) + _cable_rows(10)
    cfg = fleet_file.load(Path(__file__).resolve().parents[1] / "missions" / "fleets" / "two_hose.yaml")
    model = hose.HoseModel.of(cfg.world.hoses[0], {"q1": 0.75, "q2": 0.75})
    start = {0: np.array([0.0, 0.0, 1.5]), 10: np.array([0.6, 0.0, 1.5])}
    target = {0: np.array([2.0, 1.0, 1.5]), 10: np.array([2.6, 1.0, 1.5])}
    t0 = time.perf_counter()
    move = hose.QuasiStaticMove(model, start, target, 6.0)
    law = hose.HoseControl(model, move)
    setup = time.perf_counter() - t0
    s = move(2.0).state
    x = fc.positions(s.x0, s.q, model.params)
    v = np.zeros_like(x)
    headings = [np.array([1.0, 0.0, 0.0])] * 2
    rows.append(("hose law per tick (10 links, 2 holders)", "µs", *measure(lambda: law.compute(2.0, x, v, headings),
                                                                            500, 10)))  # fmt: skip
    for what, unit, p50, p99 in rows:
        print(f"{what:42s} {p50:9.2f} {unit} median, {p99:9.2f} {unit} p99")
    print(f"{'hose step set-up (6 s move, 10 links)':42s} {setup:9.2f} s once")


if __name__ == "__main__":
    main()
