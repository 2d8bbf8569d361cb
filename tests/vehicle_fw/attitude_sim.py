"""In-process simulation of the §3.4 attitude experiments (no sockets): the true plant with an unknown added mass
and disturbance, the firmware's attitude controller at 800 Hz with a zero-order hold.

The plant is :mod:`dynamics.quadrotor` with the added mass's inertia (3.45) and the torque of its weight (3.44,
z-up sign) plus the external torque θ_t of Case I (3.46) or Case II (3.47)–(3.48). The position loop of the circle
experiments is (3.39)–(3.42) in the z-up form; it is given the total mass so that what is measured is the attitude
controller's handling of the unknown inertia and torques. Case II's printed θ_t is a scalar (errata): it is applied
about each body axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from dynamics import quadrotor, so3
from dynamics.integrators import rk4_step
from dynamics.rigid_body import RigidBodyState
from vehicle_fw import attitude_control
from vehicle_fw.attitude_control import AttitudeController, L1Gains

H = 1.0 / 800.0  # s, firmware step
NOMINAL = quadrotor.QuadrotorParams(mass=1.129, inertia=np.diag([6.968e-3, 6.211e-3, 10.34e-3]))
ADDED_MASS = 0.5  # kg, §3.4
ADDED_AT = np.array([0.2, 0.2, 0.2])  # m, body frame
K_X, K_V = 4.0, 3.2  # §3.4 position gains


def case_one_torque(_t: float) -> np.ndarray:
    return np.array([0.95, 0.25, -0.5])


def case_two_torque(t: float) -> np.ndarray:
    s = 0.5 * (math.cos(t) + 0.5 * math.cos(3 * t + 0.23) + 0.5 * math.cos(5 * t - 0.4) + 0.5 * math.cos(7 * t + 2.09))
    return np.full(3, s)


def true_inertia(added_mass: float) -> np.ndarray:
    return NOMINAL.inertia + quadrotor.added_mass_inertia(added_mass, ADDED_AT)


def disturbance(R: np.ndarray, t: float, added_mass: float, external: Callable[[float], np.ndarray]) -> np.ndarray:
    return external(t) + quadrotor.added_mass_gravity_torque(added_mass, ADDED_AT, R)


def no_torque(_t: float) -> np.ndarray:
    return np.zeros(3)


def sweep_final_errors(
    rolls_true_deg: np.ndarray,
    rolls_ref_deg: np.ndarray,
    added_mass: float,
    duration: float,
    gains: L1Gains | None = None,
) -> np.ndarray:
    """Ψ(R, I) after ``duration`` for every (true, reference) initial roll pair, desired attitude level (Fig. 3.7).

    Each case has a controller of its own (the firmware's state record), reset to the reference roll.
    """
    psi, _settle = sweep(rolls_true_deg, rolls_ref_deg, added_mass, duration, gains)
    return psi


def sweep(
    rolls_true_deg: np.ndarray,
    rolls_ref_deg: np.ndarray,
    added_mass: float,
    duration: float,
    gains: L1Gains | None = None,
    threshold_deg: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(Ψ(R, I) at ``duration``, settling time [s]) for every (true, reference) initial roll pair, desired level:
    the settling time is the end of the last step whose attitude error ‖log R‖ was at least ``threshold_deg``
    (0 if never), so a case has converged "within T" when it is ≤ T and the run is longer than T."""
    pairs = [(a, b) for a in rolls_true_deg for b in rolls_ref_deg]
    n = len(pairs)
    J_true = true_inertia(added_mass)
    J_true_inv = np.linalg.inv(J_true)
    states, configs = [], []
    R = np.empty((n, 3, 3))
    W = np.zeros((n, 3))
    for i, (roll, roll_ref) in enumerate(pairs):
        R[i] = so3.from_euler_zyx(math.radians(roll), 0.0, 0.0)
        ctl = AttitudeController(NOMINAL.inertia, gains)
        ctl.reset(so3.from_euler_zyx(math.radians(roll_ref), 0.0, 0.0), np.zeros(3))
        states.append(ctl._st)
        configs.append(ctl._cfg)
    # Each case is integrated with the firmware's own compiled controller (what AttitudeController.moment calls)
    # in one compiled loop: 361 Python controller calls and numpy's per-call overhead would cost ~20 s a sweep.
    weight = np.array([0.0, 0.0, -added_mass * quadrotor.GRAVITY])
    trace_at_threshold = 1.0 + 2.0 * math.cos(math.radians(threshold_deg))  # tr R = 1 + 2 cos θ
    psi, settle = _final_errors(
        np.concatenate(states), np.concatenate(configs), R, W, J_true, J_true_inv, ADDED_AT, weight, H,
        round(duration / H), trace_at_threshold,
    )  # fmt: skip
    shape = (len(rolls_true_deg), len(rolls_ref_deg))
    return psi.reshape(shape), settle.reshape(shape)


@njit(cache=True)
def _rates(R, W, M, J, J_inv, r, weight):
    """Ṙ = R Ω^, Ω̇ = J⁻¹(M − Ω × JΩ + r × Rᵀ m g): the plant with the added mass's weight at r (body)."""
    torque = M - np.cross(W, J @ W) + np.cross(r, R.T @ weight)
    W_hat = np.array([[0.0, -W[2], W[1]], [W[2], 0.0, -W[0]], [-W[1], W[0], 0.0]])
    return R @ W_hat, J_inv @ torque


@njit(cache=True)
def _final_errors(states, configs, R0, W0, J, J_inv, r, weight, h, steps, trace_at_threshold):
    """(Ψ(R, I) after ``steps`` steps of length h [s], settling time [s]) for each case i: the controller of record i
    drives the plant from (R0[i], W0[i]) towards the level attitude at rest; RK4 with a zero-order hold, projected
    back onto SO(3). The settling time is the end of the last step with tr R ≤ ``trace_at_threshold``."""
    eye, zero = np.eye(3), np.zeros(3)
    psi = np.empty(R0.shape[0])
    settle = np.zeros(R0.shape[0])
    for i in range(R0.shape[0]):
        R, W = R0[i].copy(), W0[i].copy()
        last_above = 0 if np.trace(R) <= trace_at_threshold else -1
        for step in range(steps):
            M = attitude_control.moment(states[i : i + 1], configs[i : i + 1], R, W, eye, zero, zero, h)
            a1, b1 = _rates(R, W, M, J, J_inv, r, weight)
            a2, b2 = _rates(R + 0.5 * h * a1, W + 0.5 * h * b1, M, J, J_inv, r, weight)
            a3, b3 = _rates(R + 0.5 * h * a2, W + 0.5 * h * b2, M, J, J_inv, r, weight)
            a4, b4 = _rates(R + h * a3, W + h * b3, M, J, J_inv, r, weight)
            R = R + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            W = W + (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            R = 0.5 * R @ (3.0 * eye - R.T @ R)  # one Newton-Schulz step to the nearest rotation (error ~h⁵ here)
            if np.trace(R) <= trace_at_threshold:
                last_above = step + 1
        psi[i] = 0.5 * (3.0 - np.trace(R))
        settle[i] = (last_above + 1) * h if last_above >= 0 else 0.0
    return psi, settle


@dataclass
class CircleRun:
    t: np.ndarray  # s
    position_error: np.ndarray  # m, ‖x − x_d‖
    psi: np.ndarray  # Ψ(R, R_d)
    psi_tilde: np.ndarray  # Ψ̃(R̂, R), true vs reference (nan without L1)
    e_Omega_tilde: np.ndarray  # ‖ẽ_Ω‖ rad/s (nan without L1)
    theta_hat: np.ndarray  # (n, 3) N·m
    diverged: bool


def fly_circle(
    l1: bool,
    external: Callable[[float], np.ndarray],
    duration: float,
    roll0_deg: float = 178.0,
    added_mass: float = ADDED_MASS,
    sample_every: int = 8,
) -> CircleRun:
    """The circle (3.43), ρ = 1 m, ω = 2 rad/s, from an almost inverted start (178° roll), Cases I/II."""
    mass = NOMINAL.mass + added_mass
    plant = quadrotor.QuadrotorParams(mass=mass, inertia=true_inertia(added_mass))
    ctl = AttitudeController(NOMINAL.inertia, l1_enabled=l1)
    x0 = np.array([1.0, 0.0, 0.0])
    y = RigidBodyState(x0, np.zeros(3), so3.from_euler_zyx(math.radians(roll0_deg), 0, 0), np.zeros(3)).pack()
    R_d_prev = None
    rows = []
    thetas = []
    diverged = False
    e3 = np.array([0.0, 0.0, 1.0])
    for i in range(round(duration / H)):
        t = i * H
        s = RigidBodyState.unpack(y)
        x_d = np.array([math.cos(2 * t), math.sin(2 * t), 0.0])
        v_d = np.array([-2 * math.sin(2 * t), 2 * math.cos(2 * t), 0.0])
        a_d = -4.0 * x_d
        F = -K_X * (s.x - x_d) - K_V * (s.v - v_d) + mass * quadrotor.GRAVITY * e3 + mass * a_d  # (3.39)
        R_d = quadrotor.commanded_attitude(F, quadrotor.heading(0.0))  # (3.41)–(3.42), z up
        Omega_d = np.zeros(3) if R_d_prev is None else so3.vee(R_d_prev.T @ R_d - R_d.T @ R_d_prev) / H
        R_d_prev = R_d
        f = float(F @ s.R[:, 2])  # (3.40)
        M = ctl.moment(s.R, s.Omega, R_d, Omega_d, np.zeros(3), H)

        def rhs(tt, z, f=f, M=M):
            st = RigidBodyState.unpack(z)
            return quadrotor.derivative(st, f, M, plant, M_ext=disturbance(st.R, tt, added_mass, external))

        y = rk4_step(rhs, t, y, H, quadrotor.project)
        if not np.all(np.isfinite(y)) or np.linalg.norm(y[:3]) > 100.0:
            diverged = True
            break
        if i % sample_every == 0:
            s = RigidBodyState.unpack(y)
            if l1:
                pt = so3.configuration_error(ctl.R_hat, s.R)
                et = float(np.linalg.norm(ctl.Omega_hat - ctl.R_hat.T @ s.R @ s.Omega))
            else:
                pt = et = math.nan
            rows.append((t + H, float(np.linalg.norm(s.x - x_d)), so3.configuration_error(s.R, R_d), pt, et))
            thetas.append(ctl.theta_hat.copy())
    arr = np.array(rows) if rows else np.zeros((0, 5))
    return CircleRun(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], np.array(thetas), diverged)
