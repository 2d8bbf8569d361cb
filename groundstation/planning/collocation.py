"""Direct-collocation planner for a quadrotor with a cable-suspended point-mass payload, dissertation chapter 5.

CasADi Opti + IPOPT (MUMPS, exact Hessian). World ENU, z up, gravity −g e₃; SI units (m, s, kg, N); q ∈ S²
points from the quadrotor to the payload (hanging: q = −e₃), x_Q = x_L − l q (5.7).

Decision variables on N uniform nodes t_k = k t_f/(N − 1), k = 0…N−1 (§5.2–5.3):

- x_L⁽ⁱ⁾(t_k) ∈ ℝ³, i = 0…6: payload position and its derivatives, the flat outputs (5.8);
- T_k ≥ 0 [N] cable tension, l_k ≤ l0 [m] quadrotor–payload distance (the cable as a prismatic joint), q_k ∈ ℝ³
  with ‖q_k‖² = 1 (the direction from quadrotor to payload, also when slack);
- t_f [s], free in ``SolverSettings.t_f_bounds`` unless ``t_f_fixed`` is set (one Δt = t_f/(N − 1) for all
  intervals);
- per obstacle and check point the dual variables λ, μ (and s for (5.20)) of :mod:`groundstation.planning.obstacles`.

The taut model (5.4) in exp-map coordinates is not used: the flatness parameterisation (5.8)–(5.10) replaces it,
so (5.4d)'s missing gravity (errata) does not enter.

Constraints:

- trapezoidal collocation (5.11b) x_L⁽ⁱ⁾_{k+1} − x_L⁽ⁱ⁾_k = Δt/2 (x_L⁽ⁱ⁺¹⁾_{k+1} + x_L⁽ⁱ⁺¹⁾_k), i = 0…5;
- payload dynamics (5.9) = (5.11c): −T_k q_k = m_L (ẍ_L(t_k) + g e₃). With ‖q‖ = 1 it fixes T = m_L ‖ẍ_L + g e₃‖
  and, when T > 0, q = −(ẍ_L + g e₃)/‖ẍ_L + g e₃‖ — the flatness map of :func:`dynamics.flatness.suspended_payload`;
  in free fall (T = 0) q is only held by the other constraints;
- complementarity (5.10) = (5.11d–f), relaxed: T ≥ 0, l_min ≤ l ≤ l0, T (l0 − l) ≤ ε with ε =
  ``SolverSettings.complementarity_eps`` (1e-6 N·m by default). The exact T (l0 − l) = 0 violates the constraint
  qualifications IPOPT relies on (no interior at the corner T = 0, l = l0); the relaxation keeps the slack/taut
  choice to the optimiser (no mode sequence) and a slack node's T is at most ε/(l0 − l);
- input bounds (5.13)–(5.14) as per-axis bounds on x_L⁽¹⁾…x_L⁽⁶⁾ and 0 ≤ T ≤ T_max; swing bound (5.15)
  −q·e₃ ≥ cos α_max;
- start and goal (the orders given in each :class:`BoundaryState`), waypoints (5.24) on x_L or
  x_Q = x_L − l q at a node, an optional payload workspace box;
- node guides of the state-guided window task (§5.4): at a node, the payload in a box and the swing angle α,
  cos α = −q·e₃, at least α_min;
- payload throwing (5.25) instead of a goal: x_L(t_f) + ẋ_L(t_f) t_r − ½ g t_r² e₃ = x_t with the flight time t_r
  a decision variable in ``Throw.flight_time_bounds`` (the ballistic flight after the release is not checked
  against obstacles);
- obstacles (5.16)–(5.23) by the dual formulation (5.19), or with the penetration slack of (5.20) — with the
  corrections to (5.19), (5.20) and (5.23) described in :mod:`groundstation.planning.obstacles`. They are imposed at
  the nodes (as in the text) and, by default, also at the midpoint of every interval on the interpolating
  polynomials below (``SolverSettings.obstacle_checks_per_interval``): on the Fig. 5.2 task with N = 50 the
  nodes alone let the cuboid cut 15–22 mm into the 5 cm margin between nodes, the midpoints reduce that to 3–7 mm
  for about twice the solve time (an exact check on a fine resampling is in ``tests/planning/test_obstacles.py``).

Cost (5.12), with the Δt_k of its bullet list restored on the first two terms (errata, chapter 5; checked in
``tests/planning/test_printed_equations.py``: with the weights the sum is a quadrature of ∫ x_L⁽⁶⁾ᵀQ x_L⁽⁶⁾ dt,
independent of N, while the printed sum grows like N; R0_k is R0 at every node unless
``CostWeights.R0_schedule`` sets pieces, the mode-guided window task of §5.4):

    J = S_f t_f + Σ_k w_k [x_L⁽⁶⁾ᵀ Q x_L⁽⁶⁾ + R0_k T + R1 (l0 − l)]_k + R2 Σ_{k≥1} (l_k − l_{k−1})² Δt + K Σ s,

w_k the trapezoidal weights Δt (½, 1, …, 1, ½), so that the sums are quadratures of the integrals of the
bullet list (the printed Σ_{k=1}^N … Δt_k has N weights for N − 1 intervals). The R2 term is kept as printed
((Δl)² Δt, not (Δl)²/Δt); the penetration cost K Σ s has no Δt, as in the text. The weights' defaults are in
:class:`~groundstation.planning.problem.CostWeights` (S_f = 1e5 so the §5.4 2 m hover-to-hover takes ≈ 3.6 s).

Corrected equations, all checked in ``tests/planning/test_printed_equations.py``: (5.12) (Δt, above); (5.19)
(λ, μ ≥ 0 and ‖Aᵀλ‖₂ ≤ 1; dual maximum = exact distance), (5.20) (‖Aᵀλ‖₂ = 1, else vacuous), (5.23)
(a_r = π (q₀ + q)/‖q₀ + q‖). Used as printed and checked there too: (5.7), (5.9) against the project's taut model,
(5.11b) (second order), (5.15), (5.17)/(5.21) (the cuboid spans payload → quadrotor).

Numerics. Every variable block is scaled (``Opti.set_linear_scale``) by its magnitude in the initial guess, and
each constraint block is divided by its natural size, so IPOPT sees O(1) quantities although x_L⁽⁶⁾ reaches 10²–10³
m/s⁶. IPOPT's own return status is reported unchanged; a result counts as a success only if IPOPT reports
``Solve_Succeeded`` or ``Solved_To_Acceptable_Level`` *and* the returned nodes pass an independent numpy check of
(5.9), (5.11b), ‖q‖ = 1, the bounds, the complementarity, the boundary conditions and the waypoints
(:attr:`PlanResult.residuals`). A failed solve still carries IPOPT's last iterate for diagnosis, but
:meth:`PlanResult.sample` refuses to interpolate it unless asked explicitly.

Interpolation (:meth:`PlanResult.sample`): the trapezoidal collocation's own polynomials (Betts; Kelly 2017),
level by level — on [t_k, t_{k+1}] the derivative x_L⁽ⁱ⁺¹⁾ is the linear interpolant of its node values and
x_L⁽ⁱ⁾ its integral from x_L⁽ⁱ⁾_k,

    x_L⁽ⁱ⁾(t_k + τ) = x_L⁽ⁱ⁾_k + τ x_L⁽ⁱ⁺¹⁾_k + τ²/(2Δt) (x_L⁽ⁱ⁺¹⁾_{k+1} − x_L⁽ⁱ⁺¹⁾_k),   i = 0…5,

which meets x_L⁽ⁱ⁾_{k+1} at τ = Δt exactly because (5.11b) holds; x_L⁽⁶⁾ is linear. Each level is C¹ in time and
its derivative is the linear interpolant of the next level (not that level's own quadratic: the two differ by
O(Δt²)). T and l are linear; q is the normalised linear interpolant (nlerp); x_Q = x_L − l q.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from groundstation.planning import guess as guesses
from groundstation.planning import inputs
from groundstation.planning.obstacles import (
    DualInit,
    dual_distance,
    dual_residual,
    dual_terms,
    heuristic_dual_init,
)
from groundstation.planning.problem import (
    DERIVATIVE_ORDER,
    TABLE_5_1,
    CostWeights,
    ObstacleFormulation,
    SolverSettings,
    Task,
    Throw,
    VehicleParams,
    WaypointTarget,
)

E3 = np.array([0.0, 0.0, 1.0])
SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class PlanningError(RuntimeError):
    """Raised when a failed plan is used as a trajectory."""


@dataclass(frozen=True)
class PlanSample:
    """A plan evaluated at times t (M,): x_L (7, M, 3) stacked derivatives, T (M,) N, l (M,) m, q (M, 3),
    x_Q (M, 3) m."""

    t: np.ndarray
    x_L: np.ndarray
    T: np.ndarray
    l: np.ndarray
    q: np.ndarray
    x_Q: np.ndarray


@dataclass(frozen=True)
class PlanResult:
    """Outcome of :func:`solve`. The node arrays are IPOPT's last iterate; trust them only if ``success``."""

    status: str  # IPOPT's return status, e.g. "Solve_Succeeded", "Infeasible_Problem_Detected"
    success: bool  # IPOPT succeeded and the nodes pass the residual check
    message: str  # why not, when not
    iterations: int
    solve_time: float  # s, IPOPT's wall time (t_wall_total, including function evaluations)
    cost: float
    t_f: float  # s
    time: np.ndarray  # (N,) s
    x_L: np.ndarray  # (7, N, 3): x_L⁽ⁱ⁾ in m/sⁱ
    T: np.ndarray  # (N,) N
    l: np.ndarray  # (N,) m
    q: np.ndarray  # (N, 3)
    x_Q: np.ndarray  # (N, 3) m, x_L − l q
    residuals: dict[str, float]
    flight_time: float | None = None  # s, t_r of a throw (5.25): release at t_f, at the target t_f + t_r
    # thrust and moment the plan asks for by flatness against the vehicle's limits
    # (groundstation.planning.inputs.input_summary); not part of ``success``: a plan over the limits is still the
    # NLP's solution, and missions refuse to fly it
    inputs: dict = field(default_factory=dict)
    # per point set (nodes, then each check fraction) and obstacle: λ (m, M), μ (6, M), s (M,); M = N or N − 1
    duals: tuple[DualInit, ...] = ()
    lam_g: np.ndarray | None = field(default=None, repr=False)  # IPOPT's constraint multipliers, for warm starts
    signature: tuple = field(default=(), repr=False)  # structure of the NLP, for warm starts

    @property
    def nodes(self) -> int:
        return self.time.size

    def raise_for_status(self) -> PlanResult:
        if not self.success:
            raise PlanningError(f"planning failed: {self.status}: {self.message}")
        return self

    def sample(self, t: float | np.ndarray, allow_failed: bool = False) -> PlanSample:
        """The plan at times t [s] (clipped to [0, t_f]) by the collocation polynomials (module docstring)."""
        if not (self.success or allow_failed):
            self.raise_for_status()
        ts, k, frac, out = interpolate_chain(self.time, self.x_L, t)
        T = self.T[k] + frac * (self.T[k + 1] - self.T[k])
        l = self.l[k] + frac * (self.l[k + 1] - self.l[k])
        q = self.q[k] + frac[:, None] * (self.q[k + 1] - self.q[k])
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        return PlanSample(t=ts, x_L=out, T=T, l=l, q=q, x_Q=out[0] - l[:, None] * q)


def interpolate_chain(time: np.ndarray, x_L: np.ndarray, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The derivative chain at times t (clipped to the nodes' span) by the trapezoidal collocation's own
    polynomials: x_L⁽⁶⁾ linear on each interval, and each lower order the integral of the next one's interpolant,
    so every order passes through its nodes. Returns (t, interval index, fraction of the interval, (7, n, 3))."""
    nodes = len(time)
    ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), time[0], time[-1])
    dt = (time[-1] - time[0]) / (nodes - 1)
    k = np.clip(np.floor((ts - time[0]) / dt).astype(int), 0, nodes - 2)
    tau = ts - time[k]
    X = x_L
    out = np.empty((DERIVATIVE_ORDER + 1, ts.size, 3))
    out[DERIVATIVE_ORDER] = X[DERIVATIVE_ORDER, k] + (tau / dt)[:, None] * (
        X[DERIVATIVE_ORDER, k + 1] - X[DERIVATIVE_ORDER, k]
    )
    for i in range(DERIVATIVE_ORDER):
        slope0, slope1 = X[i + 1, k], X[i + 1, k + 1]
        out[i] = X[i, k] + tau[:, None] * slope0 + (tau**2 / (2.0 * dt))[:, None] * (slope1 - slope0)
    return ts, k, tau / dt, out


# --------------------------------------------------------------------------------------------------- NLP build


@dataclass
class _Nlp:
    opti: ca.Opti
    X: list  # 7 × (3, N)
    T: ca.MX  # (1, N)
    l: ca.MX
    q: ca.MX  # (3, N)
    t_f: ca.MX | float
    t_r: ca.MX | None  # flight time of a throw (5.25)
    duals: list  # per point set and obstacle (lam (m, M), mu (6, M), s (1, M) or None)
    cost: ca.MX


def _row(x: np.ndarray) -> ca.DM:
    return ca.DM(np.asarray(x, dtype=float).reshape(1, -1))


def _col(x: np.ndarray) -> ca.DM:
    return ca.DM(np.asarray(x, dtype=float).reshape(-1, 1))


def _level_scales(g: guesses.NodeGuess, vehicle: VehicleParams) -> list[float]:
    """Magnitude of each derivative level in the guess, floored so that a zero guess still gets a sane scale."""
    scales = [max(1.0, float(np.max(np.abs(g.x_L[0]))))]
    for i in range(1, DERIVATIVE_ORDER + 1):
        scales.append(max(float(np.max(np.abs(g.x_L[i]))), 1e-2 * vehicle.derivative_bounds[i - 1], 1e-3))
    return scales


def _build(
    task: Task, vehicle: VehicleParams, weights: CostWeights, settings: SolverSettings, g0: guesses.NodeGuess
) -> _Nlp:
    N = settings.nodes
    opti = ca.Opti()
    scales = _level_scales(g0, vehicle)
    X = []
    for i in range(DERIVATIVE_ORDER + 1):
        Xi = opti.variable(3, N)
        opti.set_linear_scale(Xi, scales[i])
        X.append(Xi)
    T, l, q = opti.variable(1, N), opti.variable(1, N), opti.variable(3, N)
    opti.set_linear_scale(T, vehicle.m_L * vehicle.g)
    opti.set_linear_scale(l, vehicle.l0)
    if settings.t_f_fixed is None:
        t_f = opti.variable()
        opti.set_linear_scale(t_f, g0.t_f)
        opti.subject_to(opti.bounded(settings.t_f_bounds[0], t_f, settings.t_f_bounds[1]))
    else:
        t_f = float(settings.t_f_fixed)
    dt = t_f / (N - 1)

    _constrain_chain(opti, X, dt, scales, vehicle)
    _constrain_cable(opti, X, T, l, q, vehicle, settings.complementarity_eps)
    t_r = _constrain_task(opti, X, l, q, task, scales, vehicle.g)
    duals = []
    for fraction in obstacle_fractions(settings):
        points = (X[0], l, q) if fraction is None else _interval_points(X[0], X[1], l, q, dt, fraction)
        for obs in task.obstacles:
            duals.append(_add_obstacle(opti, *points, obs, vehicle, task.d_min, task.obstacle_formulation))
    penetration = sum((ca.sum2(s) for _, _, s in duals if s is not None), ca.MX(0))
    cost = _cost(X, T, l, t_f, dt, vehicle, weights) + weights.K_penetration * penetration
    opti.minimize(cost)
    return _Nlp(opti=opti, X=X, T=T, l=l, q=q, t_f=t_f, t_r=t_r, duals=duals, cost=cost)


def _constrain_chain(opti: ca.Opti, X: list, dt, scales: list[float], vehicle: VehicleParams) -> None:
    """(5.11b) trapezoidal collocation along the derivative chain (5.8), and (5.13) its per-axis bounds; each row
    divided by its level's scale."""
    for i in range(DERIVATIVE_ORDER):
        defect = X[i][:, 1:] - X[i][:, :-1] - 0.5 * dt * (X[i + 1][:, 1:] + X[i + 1][:, :-1])
        opti.subject_to(defect / scales[i] == 0)
    for i in range(1, DERIVATIVE_ORDER + 1):
        bound = vehicle.derivative_bounds[i - 1] / scales[i]
        opti.subject_to(opti.bounded(-bound, X[i] / scales[i], bound))


def _constrain_cable(opti: ca.Opti, X: list, T, l, q, vehicle: VehicleParams, eps: float) -> None:
    """(5.9) payload dynamics with ‖q‖ = 1, (5.10) relaxed to T (l0 − l) ≤ ε, (5.11f), (5.14), (5.15)."""
    N = T.shape[1]
    T_hover = vehicle.m_L * vehicle.g
    gravity = ca.repmat(_col(vehicle.g * E3), 1, N)
    opti.subject_to((vehicle.m_L * (X[2] + gravity) + q * ca.repmat(T, 3, 1)) / T_hover == 0)
    opti.subject_to(ca.sum1(q**2) == 1)
    opti.subject_to(opti.bounded(0.0, T, vehicle.T_max))
    opti.subject_to(opti.bounded(vehicle.l_min, l, vehicle.l0))
    scale = T_hover * vehicle.l0
    opti.subject_to(T * (vehicle.l0 - l) / scale <= eps / scale)
    opti.subject_to(-q[2, :] >= np.cos(vehicle.alpha_max))


def _constrain_task(opti: ca.Opti, X: list, l, q, task: Task, scales: list[float], g: float) -> ca.MX | None:
    """Start and goal states, (5.24) waypoints on x_L or x_Q = x_L − l q, node guides, the payload workspace box,
    the throw (5.25); returns the throw's flight time t_r (None without a throw)."""
    N = l.shape[1]
    for state, node in ((task.start, 0), (task.goal, N - 1)):
        if state is None:
            continue
        opti.subject_to(X[0][:, node] == _col(state.position))
        for i, value in enumerate(state.derivatives, start=1):
            opti.subject_to(X[i][:, node] / scales[i] == _col(value) / scales[i])
    for wp in task.waypoints:
        if not -N <= wp.node < N:
            raise ValueError(f"waypoint node {wp.node} outside the {N} nodes")
        k = wp.node % N
        point = X[0][:, k] if wp.target is WaypointTarget.PAYLOAD else X[0][:, k] - l[k] * q[:, k]
        p = _col(wp.position)
        if wp.tolerance > 0.0:
            opti.subject_to(opti.bounded(p - wp.tolerance, point, p + wp.tolerance))
        else:
            opti.subject_to(point == p)
    for guide in task.guides:
        if not -N <= guide.node < N:
            raise ValueError(f"guide node {guide.node} outside the {N} nodes")
        k = guide.node % N
        if guide.payload_lower is not None:
            opti.subject_to(X[0][:, k] >= _col(guide.payload_lower))
        if guide.payload_upper is not None:
            opti.subject_to(X[0][:, k] <= _col(guide.payload_upper))
        if guide.swing_min is not None:
            opti.subject_to(-q[2, k] <= np.cos(guide.swing_min))
    if task.payload_lower is not None:
        opti.subject_to(ca.vec(X[0] - ca.repmat(_col(task.payload_lower), 1, N)) >= 0)
    if task.payload_upper is not None:
        opti.subject_to(ca.vec(ca.repmat(_col(task.payload_upper), 1, N) - X[0]) >= 0)
    if task.throw is None:
        return None
    t_r = opti.variable()
    lo, hi = task.throw.flight_time_bounds
    opti.subject_to(opti.bounded(lo, t_r, hi))
    landing = X[0][:, N - 1] + X[1][:, N - 1] * t_r - _col(0.5 * g * E3) * t_r**2
    opti.subject_to(landing == _col(task.throw.target))
    return t_r


def ballistic_miss(throw: Throw, x_r: np.ndarray, v_r: np.ndarray, g: float) -> tuple[float, float]:
    """(flight time [s], miss distance [m]) of a payload released at x_r with v_r, solved independently of the
    NLP: t_r is the descending root of the vertical equation of (5.25), the miss the horizontal distance to the
    target then (inf when the release never comes down to the target's height)."""
    dz = x_r[2] - throw.target[2]
    disc = v_r[2] ** 2 + 2.0 * g * dz
    if disc < 0.0:
        return math.nan, math.inf
    t_r = (v_r[2] + math.sqrt(disc)) / g
    miss = float(np.linalg.norm(x_r[:2] + v_r[:2] * t_r - throw.target[:2]))
    return t_r, miss


def _cost(X: list, T, l, t_f, dt, vehicle: VehicleParams, weights: CostWeights):
    """(5.12) with the Δt of its bullet list, as trapezoidal weights (module docstring); without the K s term."""
    N = T.shape[1]
    w = np.ones(N)
    w[[0, -1]] = 0.5
    x6 = X[DERIVATIVE_ORDER]
    R0 = _row(weights.R0_per_node(N))
    running = ca.sum1(ca.repmat(_col(weights.Q), 1, N) * x6**2) + R0 * T + weights.R1 * (vehicle.l0 - l)
    return weights.S_f * t_f + dt * ca.dot(_row(w), running) + weights.R2 * dt * ca.sumsqr(l[1:] - l[:-1])


def obstacle_fractions(settings: SolverSettings) -> list[float | None]:
    """Where the obstacle constraints are imposed: None for the nodes, then the fractions j/(m + 1), j = 1…m, of
    every interval for m = ``SolverSettings.obstacle_checks_per_interval``."""
    m = settings.obstacle_checks_per_interval
    return [None] + [j / (m + 1) for j in range(1, m + 1)]


def _interval_points(x, v, l, q, dt, fraction: float):
    """x_L, l, q at t_k + fraction·Δt on every interval by the collocation polynomials (module docstring):
    x_L quadratic from x_L and ẋ_L, l linear, q normalised linear. Works on CasADi (3, N) and numpy (N, 3)."""
    f = fraction
    if isinstance(x, ca.MX):
        xp = x[:, :-1] + dt * (f * v[:, :-1] + 0.5 * f**2 * (v[:, 1:] - v[:, :-1]))
        lp = l[:, :-1] + f * (l[:, 1:] - l[:, :-1])
        qt = q[:, :-1] + f * (q[:, 1:] - q[:, :-1])
        return xp, lp, qt / ca.repmat(ca.sqrt(ca.sum1(qt * qt)), 3, 1)
    xp = x[:-1] + dt * (f * v[:-1] + 0.5 * f**2 * (v[1:] - v[:-1]))
    lp = l[:-1] + f * (l[1:] - l[:-1])
    qt = q[:-1] + f * (q[1:] - q[:-1])
    return xp, lp, qt / np.linalg.norm(qt, axis=1, keepdims=True)


def _add_obstacle(
    opti: ca.Opti, x_L, l, q, obs, vehicle: VehicleParams, d_min: float, formulation: ObstacleFormulation
):
    """The dual constraints of :mod:`groundstation.planning.obstacles` at M points (x_L (3, M), l (1, M),
    q (3, M)); returns the new variables λ (m, M), μ (6, M) and s (1, M) or None."""
    penetration = formulation is ObstacleFormulation.MIN_PENETRATION
    M = x_L.shape[1]
    m = obs.A.shape[0]
    lam = opti.variable(m, M)
    mu = opti.variable(6, M)
    opti.subject_to(ca.vec(lam) >= 0)
    opti.subject_to(ca.vec(mu) >= 0)
    dual_obj, residual = dual_terms(x_L, l, q, lam, mu, obs, vehicle)
    opti.subject_to(residual == 0)  # Gᵀμ + R_QLᵀAᵀλ = 0
    w = ca.DM(obs.A.T) @ lam
    if penetration:
        opti.subject_to(ca.sum1(w * w) == 1)  # signed distance: ‖Aᵀλ‖₂ = 1, else (5.20) is vacuous
    else:
        opti.subject_to(ca.sum1(w * w) <= 1)  # ‖Aᵀλ‖₂ ≤ 1
    if not penetration:
        opti.subject_to(dual_obj >= d_min)
        return lam, mu, None
    s = opti.variable(1, M)
    opti.subject_to(s >= 0)
    opti.subject_to(dual_obj >= d_min - s)
    return lam, mu, s


def _signature(task: Task, settings: SolverSettings) -> tuple:
    return (
        settings.nodes,
        settings.t_f_fixed is None,
        tuple(-1 if s is None else len(s.derivatives) for s in (task.start, task.goal)),
        tuple((wp.node, wp.tolerance > 0.0, wp.target) for wp in task.waypoints),
        tuple((g.node, g.payload_lower is None, g.payload_upper is None, g.swing_min is None) for g in task.guides),
        task.throw is None,
        tuple(o.A.shape for o in task.obstacles),
        task.obstacle_formulation,
        settings.obstacle_checks_per_interval,
        task.payload_lower is None,
        task.payload_upper is None,
    )


# ------------------------------------------------------------------------------------------ guesses, warm start


def _guess_from_result(prev: PlanResult, nodes: int) -> guesses.NodeGuess:
    if prev.nodes == nodes:
        return guesses.NodeGuess(t_f=prev.t_f, x_L=prev.x_L, T=prev.T, l=prev.l, q=prev.q)
    s = prev.sample(np.linspace(0.0, prev.t_f, nodes), allow_failed=True)
    return guesses.NodeGuess(t_f=prev.t_f, x_L=s.x_L, T=s.T, l=s.l, q=s.q)


def _initial_duals(
    task: Task, g0: guesses.NodeGuess, vehicle: VehicleParams, settings: SolverSettings
) -> list[DualInit]:
    """Heuristic duals at the guess, in the order of :func:`_build` (point sets outer, obstacles inner); s is set
    so that (5.20) holds at the guess."""
    out = []
    dt = g0.t_f / (g0.nodes - 1)
    for fraction in obstacle_fractions(settings):
        if fraction is None:
            x, l, q = g0.x_L[0], g0.l, g0.q
        else:
            x, l, q = _interval_points(g0.x_L[0], g0.x_L[1], g0.l, g0.q, dt, fraction)
        for obs in task.obstacles:
            init = heuristic_dual_init(x, q, obs)
            gap = np.array(
                [dual_distance(x[k], l[k], init.lam[:, k], init.mu[:, k], obs, vehicle) for k in range(len(l))]
            )
            out.append(DualInit(init.lam, init.mu, np.maximum(task.d_min - gap, 0.0)))
    return out


def _set_initial(nlp: _Nlp, g0: guesses.NodeGuess, duals: list[DualInit], task: Task, g: float) -> None:
    opti = nlp.opti
    for i, Xi in enumerate(nlp.X):
        opti.set_initial(Xi, g0.x_L[i].T)
    opti.set_initial(nlp.T, g0.T.reshape(1, -1))
    opti.set_initial(nlp.l, g0.l.reshape(1, -1))
    opti.set_initial(nlp.q, g0.q.T)
    if isinstance(nlp.t_f, ca.MX):
        opti.set_initial(nlp.t_f, g0.t_f)
    if nlp.t_r is not None:
        opti.set_initial(nlp.t_r, guesses.throw_flight_time(task, g0.x_L[0, -1], g))
    for (lam, mu, s), init in zip(nlp.duals, duals, strict=True):
        opti.set_initial(lam, init.lam)
        opti.set_initial(mu, init.mu)
        if s is not None:
            opti.set_initial(s, init.s.reshape(1, -1))


# ------------------------------------------------------------------------------------------------- residuals


def node_residuals(
    task: Task,
    vehicle: VehicleParams,
    settings: SolverSettings,
    t_f: float,
    x_L: np.ndarray,
    T: np.ndarray,
    l: np.ndarray,
    q: np.ndarray,
) -> dict[str, float]:
    """Independent numpy check of the constraints at the nodes; every entry is a violation (0 when satisfied).
    A throw is checked by :func:`ballistic_miss` from the release state alone (not with the solver's t_r).

    Collocation defects and derivative bounds are relative (to the level's magnitude, resp. its bound); the rest
    are absolute in their units (N, m, 1).
    """
    N = x_L.shape[1]
    dt = t_f / (N - 1)
    colloc = 0.0
    for i in range(DERIVATIVE_ORDER):
        defect = x_L[i, 1:] - x_L[i, :-1] - 0.5 * dt * (x_L[i + 1, 1:] + x_L[i + 1, :-1])
        colloc = max(colloc, float(np.max(np.abs(defect))) / max(1.0, float(np.max(np.abs(x_L[i])))))
    dynamics = vehicle.m_L * (x_L[2] + vehicle.g * E3) + T[:, None] * q
    bounds = 0.0
    for i in range(1, DERIVATIVE_ORDER + 1):
        b = vehicle.derivative_bounds[i - 1]
        bounds = max(bounds, float(np.max(np.abs(x_L[i]) - b)) / b)
    boundary = 0.0
    for state, node in ((task.start, 0), (task.goal, N - 1)):
        if state is None:
            continue
        boundary = max(boundary, float(np.max(np.abs(x_L[0, node] - state.position))))
        for i, value in enumerate(state.derivatives, start=1):
            boundary = max(
                boundary, float(np.max(np.abs(x_L[i, node] - value))) / max(1.0, float(np.max(np.abs(x_L[i]))))
            )
    waypoint = 0.0
    for wp in task.waypoints:
        k = wp.node % N
        point = x_L[0, k] if wp.target is WaypointTarget.PAYLOAD else x_L[0, k] - l[k] * q[k]
        waypoint = max(waypoint, float(np.max(np.abs(point - wp.position))) - wp.tolerance)
    guide = 0.0
    for gd in task.guides:
        k = gd.node % N
        if gd.payload_lower is not None:
            guide = max(guide, float(np.max(gd.payload_lower - x_L[0, k])))
        if gd.payload_upper is not None:
            guide = max(guide, float(np.max(x_L[0, k] - gd.payload_upper)))
        if gd.swing_min is not None:
            guide = max(guide, float(-q[k, 2] - np.cos(gd.swing_min)))
    throw = 0.0
    if task.throw is not None:
        t_r, miss = ballistic_miss(task.throw, x_L[0, -1], x_L[1, -1], vehicle.g)
        lo, hi = task.throw.flight_time_bounds
        throw = miss if math.isnan(t_r) else max(miss, lo - t_r, t_r - hi)
    workspace = 0.0
    if task.payload_lower is not None:
        workspace = max(workspace, float(np.max(task.payload_lower - x_L[0])))
    if task.payload_upper is not None:
        workspace = max(workspace, float(np.max(x_L[0] - task.payload_upper)))
    return {
        "collocation": colloc,
        "dynamics": float(np.max(np.linalg.norm(dynamics, axis=1))),
        "unit_q": float(np.max(np.abs(np.sum(q * q, axis=1) - 1.0))),
        "tension_bounds": float(max(np.max(-T), np.max(T - vehicle.T_max), 0.0)),
        "length_bounds": float(max(np.max(vehicle.l_min - l), np.max(l - vehicle.l0), 0.0)),
        "complementarity": float(max(np.max(T * (vehicle.l0 - l)) - settings.complementarity_eps, 0.0)),
        "swing": float(max(np.max(np.cos(vehicle.alpha_max) + q[:, 2]), 0.0)),
        "derivative_bounds": max(bounds, 0.0),
        "boundary": boundary,
        "waypoints": max(waypoint, 0.0),
        "guides": max(guide, 0.0),
        "throw": max(throw, 0.0),
        "workspace": workspace,
    }


def obstacle_residuals(
    task: Task,
    vehicle: VehicleParams,
    settings: SolverSettings,
    t_f: float,
    x_L: np.ndarray,
    l: np.ndarray,
    q: np.ndarray,
    duals: tuple[DualInit, ...],
) -> float:
    """Worst violation [m or 1] of the dual constraints (5.19)/(5.20) with the returned λ, μ, s, recomputed in numpy
    at the nodes and check points. This checks the solver's bookkeeping; the geometric truth (the exact distance on
    a fine resampling) is checked in the tests."""
    if not task.obstacles:
        return 0.0
    penetration = task.obstacle_formulation is ObstacleFormulation.MIN_PENETRATION
    dt = t_f / (x_L.shape[1] - 1)
    worst = 0.0
    it = iter(duals)
    for fraction in obstacle_fractions(settings):
        if fraction is None:
            x, lp, qp = x_L[0], l, q
        else:
            x, lp, qp = _interval_points(x_L[0], x_L[1], l, q, dt, fraction)
        for obs in task.obstacles:
            d = next(it)
            for k in range(lp.size):
                lam, mu = d.lam[:, k], d.mu[:, k]
                gap = dual_distance(x[k], lp[k], lam, mu, obs, vehicle) - (task.d_min - d.s[k])
                norm2 = float(np.sum((obs.A.T @ lam) ** 2))
                worst = max(
                    worst,
                    -gap,
                    float(np.max(np.abs(dual_residual(qp[k], lam, mu, obs)))),
                    abs(norm2 - 1.0) if penetration else norm2 - 1.0,
                    float(-min(lam.min(), mu.min(), d.s[k])),
                )
    return worst


# ------------------------------------------------------------------------------------------------------ solve


def solve(
    task: Task,
    vehicle: VehicleParams = TABLE_5_1,
    weights: CostWeights | None = None,
    settings: SolverSettings | None = None,
    initial_guess: guesses.GuessFn | guesses.NodeGuess | PlanResult | None = None,
    on_iteration: Callable[[int], None] | None = None,
) -> PlanResult:
    """Plan ``task`` for ``vehicle``. Never raises for a failed solve: check ``result.success`` / ``status``.

    ``initial_guess``: None (:func:`guesses.default_guess`: the straight line, or rest to rest between the
    waypoints), a guess function (e.g. an A* path through :func:`guesses.polyline_guess`), a :class:`NodeGuess`,
    or a previous :class:`PlanResult` to warm-start from (resampled if N differs; with the same NLP structure
    IPOPT's multipliers are reused too). ``on_iteration(k)``: called after each IPOPT iteration (progress).
    """
    weights = weights or CostWeights()
    settings = settings or SolverSettings()
    N = settings.nodes
    t_f0 = settings.t_f_fixed or settings.t_f_guess or guesses.default_duration(task, vehicle, settings.t_f_bounds, N)
    prev = initial_guess if isinstance(initial_guess, PlanResult) else None
    if prev is not None:
        g0 = _guess_from_result(prev, N)
        if settings.t_f_fixed is not None:
            g0 = guesses.NodeGuess(t_f=settings.t_f_fixed, x_L=g0.x_L, T=g0.T, l=g0.l, q=g0.q)
    elif isinstance(initial_guess, guesses.NodeGuess):
        g0 = initial_guess
    elif initial_guess is None:
        g0 = guesses.default_guess(task, vehicle, N, t_f0)
    else:
        g0 = initial_guess(task, vehicle, N, t_f0)
    if g0.nodes != N:
        raise ValueError(f"initial guess has {g0.nodes} nodes, the settings {N}")

    nlp = _build(task, vehicle, weights, settings, g0)
    signature = _signature(task, settings)
    reuse = prev is not None and prev.signature == signature and prev.nodes == N
    duals = list(prev.duals) if reuse and prev.duals else _initial_duals(task, g0, vehicle, settings)
    _set_initial(nlp, g0, duals, task, vehicle.g)

    ipopt = {
        "print_level": settings.print_level,
        "sb": "yes",
        "linear_solver": "mumps",
        "hessian_approximation": "exact",
        "max_iter": settings.max_iter,
        "tol": settings.tol,
        "constr_viol_tol": settings.constr_viol_tol,
        "max_cpu_time": settings.max_cpu_time,
    }
    if reuse and prev.lam_g is not None:
        nlp.opti.set_initial(nlp.opti.lam_g, prev.lam_g)
        ipopt.update(
            {
                "warm_start_init_point": "yes",
                "mu_init": 1e-6,
                "warm_start_bound_push": 1e-9,
                "warm_start_mult_bound_push": 1e-9,
            }
        )
    ipopt.update(settings.ipopt_options)
    nlp.opti.solver("ipopt", {"print_time": False, "record_time": True, "expand": True}, ipopt)
    if on_iteration is not None:
        nlp.opti.callback(lambda k: on_iteration(int(k)))

    try:
        sol = nlp.opti.solve()
        value = sol.value
    except RuntimeError:  # IPOPT did not succeed: keep its last iterate, report its status
        value = nlp.opti.debug.value
    return _result(nlp, value, task, vehicle, settings, signature)


def _result(nlp: _Nlp, value, task: Task, vehicle: VehicleParams, settings: SolverSettings, signature) -> PlanResult:
    stats = nlp.opti.stats()
    status = str(stats.get("return_status", "unknown"))
    N = settings.nodes
    x_L = np.stack([np.asarray(value(Xi)).reshape(3, N).T for Xi in nlp.X])
    T = np.asarray(value(nlp.T)).reshape(N)
    l = np.asarray(value(nlp.l)).reshape(N)
    q = np.asarray(value(nlp.q)).reshape(3, N).T
    t_f = float(value(nlp.t_f)) if isinstance(nlp.t_f, ca.MX) else float(nlp.t_f)
    t_r = None if nlp.t_r is None else float(value(nlp.t_r))
    duals = tuple(
        DualInit(
            np.asarray(value(lam)).reshape(lam.shape),
            np.asarray(value(mu)).reshape(mu.shape),
            np.asarray(value(s)).reshape(-1) if s is not None else np.zeros(lam.shape[1]),
        )
        for lam, mu, s in nlp.duals
    )
    residuals = node_residuals(task, vehicle, settings, t_f, x_L, T, l, q)
    residuals["obstacles"] = obstacle_residuals(task, vehicle, settings, t_f, x_L, l, q, duals)
    worst = max(residuals, key=residuals.get)
    ipopt_ok = bool(stats.get("success", False)) and status in SUCCESS_STATUSES
    residual_ok = residuals[worst] <= settings.residual_tol
    if not ipopt_ok:
        message = f"IPOPT: {status}"
    elif not residual_ok:
        message = f"residual check failed: {worst} = {residuals[worst]:.3g} > {settings.residual_tol:g}"
    else:
        message = ""
    try:
        lam_g = np.asarray(value(nlp.opti.lam_g)).reshape(-1)
    except RuntimeError:
        lam_g = None
    result = PlanResult(
        status=status,
        success=bool(ipopt_ok and residual_ok),
        message=message,
        iterations=int(stats.get("iter_count", -1)),
        solve_time=float(stats.get("t_wall_total", float("nan"))),
        cost=float(value(nlp.cost)),
        t_f=t_f,
        time=np.linspace(0.0, t_f, N),
        x_L=x_L,
        T=T,
        l=l,
        q=q,
        x_Q=x_L[0] - l[:, None] * q,
        residuals=residuals,
        flight_time=t_r,
        duals=duals,
        lam_g=lam_g,
        signature=signature,
    )
    if not result.success:
        return result
    return dataclasses.replace(result, inputs=inputs.input_summary(result, vehicle))
