"""Trajectory planning for a quadrotor with a cable-suspended payload by direct collocation (dissertation ch. 5).

- :mod:`~groundstation.planning.problem` — vehicle (Table 5.1), cost weights (5.12), task (waypoints (5.24), throw
  (5.25), node guides), solver settings;
- :mod:`~groundstation.planning.collocation` — the NLP (5.8)–(5.15), (5.24), (5.25) on CasADi Opti + IPOPT, the
  result;
- :mod:`~groundstation.planning.inputs` — thrust and moment of a plan by flatness against the vehicle's limits;
- :mod:`~groundstation.planning.obstacles` — the dual obstacle constraints (5.16)–(5.23);
- :mod:`~groundstation.planning.guess` — initial guesses (straight line, polyline / A* hook);
- :mod:`~groundstation.planning.geometry` — exact box and segment distances for checking plans.
"""

from groundstation.planning.collocation import PlanningError, PlanResult, PlanSample, node_residuals, solve
from groundstation.planning.guess import NodeGuess, polyline_guess, straight_line_guess
from groundstation.planning.problem import (
    D_MIN_TABLE_5_1,
    TABLE_5_1,
    BoundaryState,
    CostWeights,
    NodeGuide,
    ObstacleFormulation,
    PolytopeObstacle,
    SolverSettings,
    Task,
    Throw,
    VehicleParams,
    Waypoint,
    WaypointTarget,
    table_5_1,
)

__all__ = [
    "D_MIN_TABLE_5_1",
    "TABLE_5_1",
    "BoundaryState",
    "CostWeights",
    "NodeGuess",
    "NodeGuide",
    "ObstacleFormulation",
    "PlanResult",
    "PlanSample",
    "PlanningError",
    "PolytopeObstacle",
    "SolverSettings",
    "Task",
    "Throw",
    "VehicleParams",
    "Waypoint",
    "WaypointTarget",
    "node_residuals",
    "polyline_guess",
    "solve",
    "straight_line_guess",
    "table_5_1",
]
