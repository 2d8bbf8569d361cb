"""The fault request: what the world can be asked to inject, as the fleet file's ``world.faults`` schedules it and
a mission's ``disturb`` step (or any client of the zenoh queryable ``sim/fault/<kind>``) asks for it at run time.

One definition for both sides. The fleet file adds ``at`` (s, simulated) to it; a mission step names the kind
``fault`` and adds ``after`` (s to wait); a runtime request carries ``fields`` alone and applies at the next step.
What each kind does is :mod:`fleet.faults`' docstring. Units SI; forces and velocities world ENU, offsets body FLU.
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field

Vec3 = tuple[float, float, float]
Fraction = Annotated[float, Field(ge=0, le=1)]

FaultKind = Literal["push", "wind", "added_mass", "motor", "kill", "mocap_dropout", "mocap_degrade", "late_replies"]
FAULT_KINDS: tuple[str, ...] = get_args(FaultKind)
VEHICLE_FAULTS = frozenset({"added_mass", "motor", "kill", "late_replies"})  # target a vehicle, not any body
NEEDS: dict[str, tuple[str, ...]] = {
    "push": ("target", "force", "duration"),
    "wind": ("velocity",),
    "added_mass": ("target", "mass", "offset"),
    "motor": ("target", "motor", "efficiency"),
    "kill": ("target",),
    "mocap_dropout": ("duration",),
    "mocap_degrade": ("duration",),
    "late_replies": ("target", "fraction"),
}


class FaultFields(BaseModel):
    """A fault's parameters; which ones a kind needs is :data:`NEEDS`."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    target: str | None = None  # body or vehicle name (a vehicle for VEHICLE_FAULTS)
    force: Vec3 | None = None  # N, world (push)
    duration: Annotated[float, Field(ge=0)] | None = None  # s (push, mocap_dropout, late_replies; wind: for ever)
    velocity: Vec3 | None = None  # m/s, world (wind, steady part)
    gust: Annotated[float, Field(ge=0)] | None = None  # m/s (wind, σ of the gusts)
    mass: Annotated[float, Field(gt=0)] | None = None  # kg (added_mass)
    offset: Vec3 | None = None  # m, body FLU (added_mass)
    motor: Annotated[int, Field(ge=1, le=4)] | None = None  # (motor)
    efficiency: Fraction | None = None  # (motor): 0 = failed
    bodies: list[str] | None = None  # (mocap_dropout, mocap_degrade), default all
    fraction: Fraction | None = None  # (late_replies) of the vehicle's steps; (mocap_degrade) of the frames lost
    latency: Annotated[float, Field(ge=0, le=1)] | None = None  # s (mocap_degrade), added to the mocap's

    def request_fields(self) -> dict:
        """The fields a runtime request carries (those given)."""
        return {k: getattr(self, k) for k in FaultFields.model_fields if getattr(self, k) is not None}


def fault_problems(
    kind: str, fields: FaultFields, path: tuple, bodies: set[str], vehicles: set[str]
) -> list[tuple[tuple, str]]:
    """What is wrong with a ``kind`` fault of these ``fields`` in a lab of these bodies and vehicles: (path, message)
    pairs, the path prefixed with ``path``."""
    out = [((*path, key), f"a {kind} fault needs {key!r}") for key in NEEDS[kind] if getattr(fields, key) is None]
    if fields.target is not None:
        pool, what = (vehicles, "vehicle") if kind in VEHICLE_FAULTS else (bodies, "body")
        if fields.target not in pool:
            names = ", ".join(sorted(pool))
            out.append(((*path, "target"), f"no {what} named {fields.target!r} (the {what}s: {names})"))
    return out
