"""Problem data of the direct-collocation planner for a quadrotor with a cable-suspended payload (dissertation ch. 5).

Plain dataclasses, no CasADi: the vehicle (Table 5.1 plus the bounds (5.13)–(5.15) that the table does not give),
the cost weights of (5.12) with the per-node R0 of the mode-guided window task, the task (start and goal states or
a throw (5.25), waypoints (5.24), node guides of the state-guided window task, obstacles (5.18)) and the solver
settings (§5.4). The NLP that uses them is :mod:`groundstation.planning.collocation`.

Frames and units: world ENU, z up, gravity −g e₃ (g = 9.81 m/s²); SI units (m, s, kg, N). The cable direction q
points from the quadrotor to the payload (hanging: q = −e₃), so x_Q = x_L − l q (5.7).

Bounds that Table 5.1 leaves open. (5.13)–(5.14) say the derivative bounds and T_max are "pre-computed from the
input bounds" without giving numbers; the defaults below are placeholders of the right size for the Table 5.1
vehicle, and every solved plan is checked against the input limits below by flatness
(:mod:`groundstation.planning.inputs`), which says whether they were tight enough:

- T_max = 2 m_L g (≈ 1.28 N): taut, T = m_L ‖ẍ_L + g e₃‖, so this allows ‖ẍ_L + g e₃‖ ≤ 2 g.
- |ẋ_L| ≤ 3 m/s, |ẍ_L| ≤ 12 m/s² per axis (above g so that the free fall of a slack cable, ẍ_L = −g e₃, stays
  admissible), and growing bounds on jerk … x_L⁽⁶⁾ that a 2 m hover-to-hover move in ~3 s uses a fraction of.
- input limits f_max = 2 (m_Q + m_L) g (thrust-to-weight 2) and M_max = 1 N·m per axis (the roll authority of a
  0.16 m-arm X frame with 5 N motors at hover), and the inertia J of chapter 6's vehicle. They are not NLP
  constraints: :mod:`groundstation.planning.inputs` evaluates f and M of a solved plan by flatness and reports a plan
  that exceeds them (missions refuse it).
- ε_z of the cuboid (5.17). The text calls it "the maximum prismatic length" but the cuboid's top is at ε_z + l(t),
  which would then reach twice the cable length above the payload; it is read here as the height the vehicle
  reaches above its centre (5 cm, a placeholder), so the cuboid spans payload → quadrotor + ε_z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from dynamics.quadrotor import GRAVITY

DERIVATIVE_ORDER = 6  # x_L, ẋ_L, …, x_L⁽⁶⁾ are the decision variables (5.8)


@dataclass(frozen=True)
class VehicleParams:
    """Quadrotor, payload and cable (Table 5.1) and the bounds of (5.13)–(5.15) and (5.17)."""

    m_Q: float  # kg, quadrotor
    m_L: float  # kg, payload
    l0: float  # m, nominal (taut) cable length
    T_max: float  # N, cable tension bound (5.14)
    alpha_max: float  # rad, swing bound (5.15): −q·e₃ ≥ cos α_max
    # per-axis bounds |x_L⁽ⁱ⁾| ≤ bound for i = 1…6: m/s, m/s², m/s³, m/s⁴, m/s⁵, m/s⁶ (5.13)
    derivative_bounds: tuple[float, float, float, float, float, float] = (3.0, 12.0, 60.0, 400.0, 3000.0, 3.0e4)
    half_width: float = 0.1275  # m, ε_x = ε_y of the cuboid (5.17); Table 5.1 gives 2ε_x = 2ε_y = 0.255 m
    height_margin: float = 0.05  # m, ε_z: the cuboid reaches this far beyond the quadrotor's centre (5.17)
    l_min: float = 0.0  # m, lower bound on the quadrotor–payload distance (5.11f)
    g: float = GRAVITY  # m/s²
    # input limits a plan is checked against after the solve (groundstation.planning.inputs); not in Table 5.1
    f_max: float = math.inf  # N, collective thrust
    M_max: float = math.inf  # N·m, per body axis
    J: tuple[float, float, float] = (6.968e-3, 6.211e-3, 10.34e-3)  # kg·m², diagonal body inertia

    def __post_init__(self) -> None:
        if len(self.derivative_bounds) != DERIVATIVE_ORDER:
            raise ValueError(f"derivative_bounds needs {DERIVATIVE_ORDER} entries (orders 1…6)")
        if self.T_max < self.m_L * self.g:
            raise ValueError("T_max below the hover tension m_L g: hovering is infeasible")


def table_5_1(**overrides: object) -> VehicleParams:
    """The planning vehicle of Table 5.1 (m_Q = 0.825 kg, m_L = 0.065 kg, l0 = 1.097 m, α_max = π/2, 2ε = 0.255 m);
    T_max, the derivative bounds and the input limits are this module's placeholders (see the module docstring);
    T_max and f_max follow the masses when those are overridden."""
    values: dict[str, object] = {"m_Q": 0.825, "m_L": 0.065, "l0": 1.097, "alpha_max": math.pi / 2, "M_max": 1.0}
    values.update(overrides)
    # the placeholder rules, for the masses in use
    values.setdefault("T_max", 2.0 * values["m_L"] * GRAVITY)
    values.setdefault("f_max", 2.0 * (values["m_Q"] + values["m_L"]) * GRAVITY)
    return VehicleParams(**values)  # type: ignore[arg-type]


TABLE_5_1 = table_5_1()
D_MIN_TABLE_5_1 = 0.05  # m, safety distance d_min of Table 5.1


@dataclass(frozen=True)
class CostWeights:
    """Weights of the cost (5.12), with the Δt_k of its bullet list on every running term (errata, chapter 5):

    J = S_f t_f + Σ_k w_k [x_L⁽⁶⁾ᵀ Q x_L⁽⁶⁾ + R0 T + R1 (l0 − l)] + Σ_k R2 (l_k − l_{k−1})² Δt + K Σ s.

    Q = I and R0 = R1 = R2 = 1 are §5.6's values; S_f (not given in the text) is chosen so that the 2 m
    hover-to-hover move of §5.4 takes about 3.6 s on the Table 5.1 vehicle (the x_L⁽⁶⁾ term scales as t_f⁻¹¹,
    so t_f ∝ S_f^(−1/12): S_f = 300 gives 5.8 s, 3e5 gives 3.3 s), and K so that a penetration costs more than
    any detour of the §5.4 tasks.
    """

    S_f: float = 1.0e5  # 1/s, weight on the final time
    Q: tuple[float, float, float] = (1.0, 1.0, 1.0)  # s¹¹/m² per axis, diagonal of Q on x_L⁽⁶⁾ (J is unitless)
    R0: float = 1.0  # 1/(N·s), tension ("taut") cost
    R1: float = 1.0  # 1/(m·s), slack cost (l0 − l)
    R2: float = 1.0  # 1/(m²·s), smoothness of l between nodes (printed with Δt, kept so)
    K_penetration: float = 1.0e6  # 1/m, weight on the penetration slacks s of (5.20)
    # R0 per node for the mode-guided window task (§5.4): ((first node, R0), …) pieces in node order, R0 above
    # before the first; a high R0 in the middle makes the tension expensive there, so the cable goes slack
    R0_schedule: tuple[tuple[int, float], ...] = ()

    def R0_per_node(self, nodes: int) -> np.ndarray:
        """R0 at each of the N nodes [1/(N·s)] from ``R0`` and ``R0_schedule``."""
        r = np.full(nodes, self.R0)
        for first, value in self.R0_schedule:
            if not 0 <= first < nodes:
                raise ValueError(f"R0_schedule node {first} outside the {nodes} nodes")
            r[first:] = value
        return r


@dataclass(frozen=True)
class BoundaryState:
    """A payload state x_L, ẋ_L, …, x_L⁽ᵏ⁾ imposed at the first or last node.

    ``derivatives[i]`` is x_L⁽ⁱ⁺¹⁾; the orders given are fixed and the rest are free. :meth:`rest` fixes
    derivatives 1…5 to zero, which at a node also fixes ẍ_L = 0 and so T = m_L g, q = −e₃, l = l0 (hover).
    """

    position: np.ndarray  # m, x_L
    derivatives: tuple[np.ndarray, ...] = ()  # x_L⁽¹⁾ … x_L⁽ᵏ⁾ in m/sⁱ

    @classmethod
    def rest(cls, position: np.ndarray | list[float], order: int = 5) -> BoundaryState:
        return cls(np.asarray(position, dtype=float), tuple(np.zeros(3) for _ in range(order)))


class WaypointTarget(Enum):
    PAYLOAD = "payload"  # x_L (5.24), first line
    QUADROTOR = "quadrotor"  # x_Q = x_L − l q (5.24), second line


@dataclass(frozen=True)
class Waypoint:
    """p − ε ≤ x(t_node) ≤ p + ε per axis (5.24), at a given node index (negative counts from the end)."""

    position: np.ndarray  # m
    node: int
    tolerance: float = 0.0  # m, ε
    target: WaypointTarget = WaypointTarget.PAYLOAD


@dataclass(frozen=True)
class PolytopeObstacle:
    """A convex obstacle 𝕆 = {y : A y ≤ b} (5.18), compact with non-empty interior. A (m×3) [-], b (m) [m]."""

    A: np.ndarray
    b: np.ndarray
    name: str = "obstacle"

    @classmethod
    def box(
        cls, lower: np.ndarray | list[float], upper: np.ndarray | list[float], name: str = "box"
    ) -> PolytopeObstacle:
        """Axis-aligned box lower ≤ y ≤ upper as six unit-normal half-spaces (unit rows keep A y − b a distance)."""
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if np.any(hi <= lo):
            raise ValueError("box needs upper > lower on every axis")
        A = np.vstack([np.eye(3), -np.eye(3)])
        return cls(A, np.concatenate([hi, -lo]), name)

    @classmethod
    def cube(cls, center: np.ndarray | list[float], side: float, name: str = "cube") -> PolytopeObstacle:
        c = np.asarray(center, dtype=float)
        return cls.box(c - 0.5 * side, c + 0.5 * side, name)

    def box_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lower, upper) [m] if this is an axis-aligned box in the form :meth:`box` builds, else None."""
        if self.A.shape == (6, 3) and np.allclose(self.A, np.vstack([np.eye(3), -np.eye(3)])):
            return -self.b[3:], self.b[:3]
        return None


@dataclass(frozen=True)
class NodeGuide:
    """State guidance at one node (§5.4, state-guided window task): the payload inside the box
    lower ≤ x_L ≤ upper, and the cable swung at least α_min from the vertical, cos α = −q·e₃ ≤ cos α_min."""

    node: int  # negative counts from the end
    payload_lower: np.ndarray | None = None  # m
    payload_upper: np.ndarray | None = None  # m
    swing_min: float | None = None  # rad, α_min


@dataclass(frozen=True)
class Throw:
    """Payload throwing (5.25): the payload is released at the last node and flies ballistically to ``target``,
    x_r + v_r t_r − ½ g t_r² e₃ = x_t, with the release state x_r, v_r and the flight time t_r chosen by the
    optimiser. A throwing task has no goal state."""

    target: np.ndarray  # m, x_t
    flight_time_bounds: tuple[float, float] = (0.05, 5.0)  # s, bounds on t_r


class ObstacleFormulation(Enum):
    SAFETY_MARGIN = "safety_margin"  # (5.19): dual distance ≥ d_min, hard
    MIN_PENETRATION = "min_penetration"  # (5.20): dual distance ≥ d_min − s, s ≥ 0, K s in the cost


@dataclass(frozen=True)
class Task:
    """What to plan: start and goal (or a throw instead of a goal), waypoints, node guides, obstacles, the payload
    workspace box."""

    start: BoundaryState
    goal: BoundaryState | None
    waypoints: tuple[Waypoint, ...] = ()
    guides: tuple[NodeGuide, ...] = ()
    throw: Throw | None = None
    obstacles: tuple[PolytopeObstacle, ...] = ()
    d_min: float = D_MIN_TABLE_5_1  # m, safety margin (5.19)
    obstacle_formulation: ObstacleFormulation = ObstacleFormulation.SAFETY_MARGIN
    payload_lower: np.ndarray | None = None  # m, optional workspace box on x_L
    payload_upper: np.ndarray | None = None  # m

    def __post_init__(self) -> None:
        if (self.goal is None) == (self.throw is None):
            raise ValueError("a task has a goal state or a throw, exactly one")


@dataclass(frozen=True)
class SolverSettings:
    """Discretisation and IPOPT settings (exact Hessian, MUMPS)."""

    nodes: int = 50  # N
    t_f_bounds: tuple[float, float] = (0.5, 20.0)  # s, bounds on the free final time
    t_f_fixed: float | None = None  # s, fix t_f instead of optimising it
    t_f_guess: float | None = None  # s, initial guess for t_f (default: from distance and the speed bound)
    # obstacle constraints also at m points inside every interval, on the collocation polynomials: the nodes
    # alone leave the corners between them unguarded (a 4 m move with N = 50 cut 1.5 cm into a 5 cm margin)
    obstacle_checks_per_interval: int = 1
    complementarity_eps: float = 1.0e-6  # N·m, relaxation of (5.10): T (l0 − l) ≤ ε
    max_iter: int = 1000
    tol: float = 1.0e-8  # IPOPT's (scaled) NLP tolerance
    constr_viol_tol: float = 1.0e-8  # IPOPT's absolute constraint-violation tolerance (unscaled)
    max_cpu_time: float = 60.0  # s
    residual_tol: float = 1.0e-6  # our own check of (5.9), (5.11b), bounds on the returned nodes
    print_level: int = 0
    ipopt_options: dict[str, object] = field(default_factory=dict)  # extra IPOPT options, passed through
