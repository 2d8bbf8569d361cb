"""Payload tracking by F_ff, GeoPD and VMPC in the simulated lab (dissertation §6.2, Fig. 6.8's comparison).

One drone of ``solo_cube`` flies its gripper (0.10 kg on a 0.80 m cable) through a (6.30) move of 1 m in 3 s and a
ramped circle (3.49) of radius 0.5 m, each controller in its own lockstep lab, in process. Two cases: the ground
station's model is exact, and the lab's cable is 4 cm longer than the ground station believes. Printed: mean load
tracking error [cm] over each segment judged by the world's truth, and VMPC's fallbacks to GeoPD.

Run: `.venv/bin/python benchmarks/bench_payload_control.py` (about 2 minutes on 2 cores).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from fleet.closed_loop import track_load

CONTROLLERS = (("F_ff", "feedforward"), ("GeoPD", "geopd"), ("VMPC", "vmpc"))


def main() -> None:
    print(f"{'cable model':22s} {'controller':10s} {'move [cm]':>10s} {'circle [cm]':>12s} {'fallbacks':>10s}")
    with tempfile.TemporaryDirectory() as tmp:
        for label, error in (("exact (0.80 m)", 0.0), ("4 cm short (0.84 m)", 0.04)):
            for name, controller in CONTROLLERS:
                r = track_load(Path(tmp), controller, error)
                print(
                    f"{label:22s} {name:10s} {r.move * 100:10.2f} {r.circle * 100:12.2f} {r.fallbacks:10d}", flush=True
                )


if __name__ == "__main__":
    main()
