"""Initial guesses for the collocation NLP of :mod:`groundstation.planning.collocation` (dissertation §5.5,
"Initial Guess").

A guess fills every primal node variable: x_L and its derivatives up to the 6th (5.8) with the shape (7, N, 3) of
the project's stacked derivatives, the tension T, the distance l and the cable direction q, and t_f. T and q come
from the guess's payload acceleration through (5.9) and l = l0 (taut), as §5.5 suggests; for a free fall
(ẍ_L + g e₃ = 0) q is set to −e₃ and T to 0.

- :func:`straight_line_guess` — rest to rest along the segment start → goal (for a throw (5.25): → the throw's
  release guess, half way to the target) with the time law
  s(τ) = ∫₀^τ σ⁶(1 − σ)⁶ dσ / B(7, 7) (degree 13), whose derivatives 1…6 vanish at both ends, so the guess
  meets the hover boundary conditions and is smooth enough for the derivative chain.
- :func:`waypoint_guess` — the default when the task has waypoints: rest to rest on each leg between consecutive
  waypoints (sorted by node), each leg on its own nodes, so that every waypoint is met at its node (a quadrotor
  waypoint p becomes the payload point p − l0 e₃ below it).
- :func:`polyline_guess` — the straight-line time law along the arc length of a polyline. This is the hook for a
  search-based guess (§5.5 suggests A*): give it the A* path's points. Corners make the higher derivatives
  discontinuous; they are set from the segment direction (x⁽ᵏ⁾ = P′(σ) σ⁽ᵏ⁾), which is exact on each segment.
- :func:`slack_guess` — the mode-guided window task (§5.4): another guess with the cable slack (T = 0,
  l = l0/2) on the nodes where the tension cost R0 is raised, so IPOPT starts on the slack side of the
  complementarity (5.10) there (from a taut guess it stays taut and reports the window infeasible).
- a previous :class:`~groundstation.planning.collocation.PlanResult` warm-starts a new solve (see
  :func:`groundstation.planning.collocation.solve`).

Units: m, s, N; world ENU.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as npp

from groundstation.planning.problem import DERIVATIVE_ORDER, Task, VehicleParams, WaypointTarget

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class NodeGuess:
    t_f: float  # s
    x_L: np.ndarray  # (7, N, 3), x_L⁽ⁱ⁾ in m/sⁱ
    T: np.ndarray  # (N,) N
    l: np.ndarray  # (N,) m
    q: np.ndarray  # (N, 3) unit

    @property
    def nodes(self) -> int:
        return self.x_L.shape[1]


GuessFn = Callable[[Task, VehicleParams, int, float], NodeGuess]


def _smoothstep_coefficients() -> np.ndarray:
    """Coefficients of s(τ), s(0) = 0, s(1) = 1, s⁽ᵏ⁾(0) = s⁽ᵏ⁾(1) = 0 for k = 1…6."""
    ds = npp.polymul(npp.polypow([0.0, 1.0], 6), npp.polypow([1.0, -1.0], 6))
    s = npp.polyint(ds)
    return s / npp.polyval(1.0, s)


_S = _smoothstep_coefficients()


def time_law(t_f: float, nodes: int) -> np.ndarray:
    """σ(t) = s(t/t_f) and its time derivatives 1…6 on the uniform grid, shape (7, N)."""
    tau = np.linspace(0.0, 1.0, nodes)
    out = np.empty((DERIVATIVE_ORDER + 1, nodes))
    coeffs = _S
    for k in range(DERIVATIVE_ORDER + 1):
        out[k] = npp.polyval(tau, coeffs) / t_f**k
        coeffs = npp.polyder(coeffs)
    return out


def cable_from_acceleration(a: np.ndarray, vehicle: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """T (N,) and q (N, 3) from the payload acceleration a (N, 3) by (5.9) (taut): T q = −m_L (a + g e₃)."""
    f = a + vehicle.g * E3
    n = np.linalg.norm(f, axis=-1)
    safe = n > 1e-9
    q = np.where(safe[:, None], -f / np.where(safe, n, 1.0)[:, None], -E3)
    return vehicle.m_L * n, q


def _finish(t_f: float, x_L: np.ndarray, vehicle: VehicleParams) -> NodeGuess:
    T, q = cable_from_acceleration(x_L[2], vehicle)
    return NodeGuess(t_f=t_f, x_L=x_L, T=T, l=np.full(x_L.shape[1], vehicle.l0), q=q)


def end_position(task: Task) -> np.ndarray:
    """Where a guess ends [m]: the goal's payload position, or for a throw half way to the target over the ground at
    the start's height (the optimiser moves the release point)."""
    if task.goal is not None:
        return np.asarray(task.goal.position, dtype=float)
    p = np.asarray(task.start.position, dtype=float).copy()
    p[:2] += 0.5 * (np.asarray(task.throw.target, dtype=float)[:2] - p[:2])
    return p


def throw_flight_time(task: Task, release: np.ndarray, g: float) -> float:
    """A guess of a throw's flight time t_r [s]: the fall from the guess's release point to the target's height,
    plus half a second of flight, within the bounds."""
    lo, hi = task.throw.flight_time_bounds
    drop = max(float(release[2] - task.throw.target[2]), 0.0)
    return float(np.clip(np.sqrt(2.0 * drop / g) + 0.5, lo, hi))


def _legs(task: Task, vehicle: VehicleParams, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Payload points start, waypoints (by node), goal, and their node indices."""
    points, at = [np.asarray(task.start.position, dtype=float)], [0]
    for wp in sorted(task.waypoints, key=lambda w: w.node % nodes):
        k = wp.node % nodes
        p = np.asarray(wp.position, dtype=float)
        if wp.target is WaypointTarget.QUADROTOR:
            p = p - vehicle.l0 * E3  # hanging below it
        if 0 < k < nodes - 1:
            points.append(p)
            at.append(k)
    points.append(end_position(task))
    at.append(nodes - 1)
    return np.array(points), np.array(at)


def _leg_duration(length: float, vehicle: VehicleParams) -> float:
    """A duration [s] at which the rest-to-rest time law peaks at half the speed bound (s′ peaks at 2.93)."""
    return max(2.0 * 2.93 * length / vehicle.derivative_bounds[0], 1.0)


def default_duration(task: Task, vehicle: VehicleParams, bounds: tuple[float, float], nodes: int = 50) -> float:
    """A t_f [s] for the initial guess: each leg of start → waypoints → goal at half the speed bound."""
    points, _ = _legs(task, vehicle, nodes)
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
    t_f = sum(_leg_duration(float(d), vehicle) for d in legs) if legs.size > 1 else _leg_duration(legs[0], vehicle)
    return float(np.clip(t_f, bounds[0], bounds[1]))


def default_guess(task: Task, vehicle: VehicleParams, nodes: int, t_f: float) -> NodeGuess:
    """:func:`waypoint_guess` if the task has waypoints, else :func:`straight_line_guess`."""
    if task.waypoints:
        return waypoint_guess(task, vehicle, nodes, t_f)
    return straight_line_guess(task, vehicle, nodes, t_f)


def waypoint_guess(task: Task, vehicle: VehicleParams, nodes: int, t_f: float) -> NodeGuess:
    """Rest to rest on each leg start → waypoint → … → goal, each waypoint reached at its node."""
    points, at = _legs(task, vehicle, nodes)
    dt = t_f / (nodes - 1)
    x_L = np.zeros((DERIVATIVE_ORDER + 1, nodes, 3))
    x_L[0] = points[0]
    for i in range(len(at) - 1):
        k0, k1 = at[i], at[i + 1]
        if k1 <= k0:
            continue
        law = time_law((k1 - k0) * dt, k1 - k0 + 1)  # (7, leg nodes)
        delta = points[i + 1] - points[i]
        x_L[:, k0 : k1 + 1] = law[:, :, None] * delta
        x_L[0, k0 : k1 + 1] += points[i]
    return _finish(t_f, x_L, vehicle)


def straight_line_guess(task: Task, vehicle: VehicleParams, nodes: int, t_f: float) -> NodeGuess:
    """Rest-to-rest along the straight segment from the start to the goal position."""
    return polyline_guess(task, vehicle, nodes, t_f, [task.start.position, end_position(task)])


def polyline_guess(
    task: Task, vehicle: VehicleParams, nodes: int, t_f: float, points: Sequence[np.ndarray]
) -> NodeGuess:
    """Rest-to-rest along a polyline of payload positions (e.g. an A* path), timed by arc length."""
    pts = np.asarray(points, dtype=float)
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    total = cum[-1]
    sigma = time_law(t_f, nodes) * total  # arc length and its derivatives
    x_L = np.zeros((DERIVATIVE_ORDER + 1, nodes, 3))
    if total <= 0.0:
        x_L[0] = pts[0]
        return _finish(t_f, x_L, vehicle)
    idx = np.clip(np.searchsorted(cum, sigma[0], side="right") - 1, 0, len(lengths) - 1)
    safe_len = np.where(lengths > 0.0, lengths, 1.0)
    direction = seg / safe_len[:, None]  # P′(σ) on each segment
    x_L[0] = pts[idx] + (sigma[0] - cum[idx])[:, None] * direction[idx]
    for k in range(1, DERIVATIVE_ORDER + 1):
        x_L[k] = sigma[k][:, None] * direction[idx]
    return _finish(t_f, x_L, vehicle)


def slack_guess(base: NodeGuess, slack: np.ndarray, vehicle: VehicleParams) -> NodeGuess:
    """``base`` with T = 0 and l = l0/2 on the nodes where the boolean mask ``slack`` (N,) is set."""
    T, l = base.T.copy(), base.l.copy()
    T[slack] = 0.0
    l[slack] = 0.5 * vehicle.l0
    return NodeGuess(t_f=base.t_f, x_L=base.x_L, T=T, l=l, q=base.q)
