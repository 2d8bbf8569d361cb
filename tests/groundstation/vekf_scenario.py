"""The §4.3 experiment of the variation-based EKF (Fig. 4.4–4.7), run once and read by tests/groundstation/
test_vekf.py and by benchmarks/fidelity.py: m = 1 kg, l = 1 m, P₀ = I₆, ℛ = 1e-3 I₃, 𝒬 = 1e-5 I₆, 𝒳₀ = [1, 0, 0, 0, 0,
0], 100 Hz position measurements, 100 initial estimates 𝒳₀ ⊕ x with x ~ N(0, P₀), and a plain EKF on the same
measurements. Units SI; q a unit vector, ω rad/s."""

from __future__ import annotations

import numpy as np

from dynamics import s2, spherical_pendulum
from dynamics.integrators import rk4_step
from groundstation.estimation import vekf
from tests.groundstation.plain_ekf import PlainEkf

PENDULUM = spherical_pendulum.PendulumParams(m=1.0, l=1.0)
DT = 0.01  # s, 100 Hz filter and measurement rate
SIM_SUBSTEPS = 10  # the truth is integrated at 1 kHz
DURATION = 5.5  # s
CONVERGED_AFTER = 5.0  # s
N_RUNS = 100
SECTION_4_3 = vekf.VekfParams(P0=np.eye(6), Q=1e-5 * np.eye(6), R=1e-3 * np.eye(3))


def _simulate_pendulum(y0: np.ndarray, steps: int) -> np.ndarray:
    """True states [q, ω] of (4.15) at the 100 Hz sample times, integrated by RK4 at 1 kHz."""
    h = DT / SIM_SUBSTEPS
    out = np.empty((steps + 1, 6))
    out[0] = y = y0
    for k in range(steps):
        for _ in range(SIM_SUBSTEPS):
            y = rk4_step(
                lambda _t, z: spherical_pendulum.derivative(z, PENDULUM), 0.0, y, h, spherical_pendulum.project
            )
        out[k + 1] = y
    return out


def run_section_4_3() -> dict:
    """Run the §4.3 experiment: 100 VEKFs and one plain EKF on the same noisy measurements."""
    rng = np.random.default_rng(20240613)
    steps = round(DURATION / DT)
    truth = _simulate_pendulum(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]), steps)
    z = PENDULUM.l * truth[:, :3] + rng.multivariate_normal(np.zeros(3), SECTION_4_3.R, size=steps + 1)
    model = vekf.PendulumModel(PENDULUM.g, PENDULUM.l)
    q_hat, w_hat, residuals, P_final = [], [], [], []
    for _ in range(N_RUNS):
        q0, w0 = s2.plus(truth[0, :3], truth[0, 3:], rng.multivariate_normal(np.zeros(6), SECTION_4_3.P0))
        f = vekf.Vekf(model, SECTION_4_3, q0, w0, PENDULUM.l)
        qs, ws, rs = [f.q], [f.omega], []
        for k in range(steps):
            f.step(DT, z[k + 1])
            qs.append(f.q)
            ws.append(f.omega)
            rs.append(f.residuals)  # time, measurement, constraint update
        q_hat.append(qs)
        w_hat.append(ws)
        residuals.append(rs)
        # P⁺ is projected along the constraint of variations based at the previous posterior.
        P_final.append((f.P, s2.variation_constraint(qs[-2], ws[-2])))
    # The plain EKF starts from a moderate error (a large one makes it diverge, which is not the point here).
    ekf = PlainEkf(PENDULUM, SECTION_4_3.P0, SECTION_4_3.Q, SECTION_4_3.R, np.array([0.8, 0.6, 0.0]), np.zeros(3), 1.0)
    ekf_q = np.empty((steps + 1, 3))
    ekf_q[0] = ekf.q
    for k in range(steps):
        ekf.step(DT, z[k + 1])
        ekf_q[k + 1] = ekf.q
    return {
        "t": DT * np.arange(steps + 1),
        "truth": truth,
        "q_hat": np.array(q_hat),
        "w_hat": np.array(w_hat),
        "residuals": np.array(residuals),
        "P_final": P_final,
        "ekf_q": ekf_q,
    }
