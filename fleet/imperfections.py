"""The imperfections of a real lab that its ground station does not know: the fleet file's ``world.imperfections``.

The ground station reads the lab as the fleet file lists it (:mod:`interfaces.lab`); a real lab differs from its
file. With ``world.imperfections`` present, the world simulates a lab drawn from the run's seed about the listed one:

    cable_length    each cable's true length:  l + δ,            δ ~ N(0, σ²)            [m]
    payload_mass    each payload's true mass:  m (1 + ε),        ε ~ N(0, σ²)            [relative]  (inertia too)
    gripper_mass    each gripper's true mass:  m (1 + ε)                                 [relative]
    airframe_mass   each quadrotor's mass:     m (1 + ε)                                 [relative]
    rotor_thrust    each rotor's thrust and torque coefficients: k (1 + ε), one ε per rotor [relative]
    mocap_latency   added to ``world.mocap.latency`` for every frame                      [s]
    mocap_jitter    each frame's latency varies by N(0, σ²), frames keep their order      [s]
    gust            still air that moves: an Ornstein–Uhlenbeck gust velocity of σ ``gust`` (2 s time constant),
                    with quadratic drag ½ρC_dA|v_r|v_r on every vehicle, gripper and payload, all run long  [m/s]

Every static draw is truncated at ±2σ: a lab weighs its parts and measures its strings, so a larger error would
have been caught. The static draws come from their own stream of the seed (``numpy.random.default_rng([seed,
STREAM])``), so the world's sensor and mocap noise is the same with and without them; the per-frame jitter and the
gusts come from the world's generator. The defaults are the sizes dissertation §6.6 implies for its lab (Prasad
Kotaru, "Dynamics and control of cable suspended payloads with quadrotors", University of California, Berkeley,
2022): parts that weigh "about" 750 g, 110 g and 150 g (a few per cent to 10 %), strings tied by hand (± a few cm),
hobby rotors (5 % spread), an OptiTrack → ROS → Wi-Fi path (≈ 20 ms) and a lab's draughts and prop wash; each
choice is argued in docs/decisions.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fleet.config import FleetConfig

STREAM = 0x1AB  # the static draws' stream of the seed
TRUNCATE = 2.0  # σ


@dataclass(frozen=True)
class TrueLab:
    """The lab the world simulates: a fleet config with the drawn values, and what the file does not hold."""

    cfg: FleetConfig  # cables, masses as drawn
    rotor_scale: np.ndarray  # (vehicles, 4), thrust and torque coefficient of each rotor / the listed one
    mocap_latency: float = 0.0  # s, added to the listed latency
    mocap_jitter: float = 0.0  # s, σ per frame
    gust: float = 0.0  # m/s, σ of the ambient gusts (0: no ambient air, no drag)
    drawn: dict = field(default_factory=dict)  # what was drawn, for the run's record


def _truncated(rng: np.random.Generator, sigma: float, size=None):
    return np.clip(rng.normal(0.0, 1.0, size), -TRUNCATE, TRUNCATE) * sigma


def realise(cfg: FleetConfig) -> TrueLab:
    """The lab of ``cfg``'s seed (the listed lab itself when the file has no ``world.imperfections``)."""
    imp = cfg.world.imperfections
    n = len(cfg.vehicles)
    if imp is None:
        return TrueLab(cfg, np.ones((n, 4)))
    rng = np.random.default_rng([cfg.seed, STREAM])
    doc = cfg.model_dump()
    drawn: dict = {"vehicles": {}, "payloads": {}}
    for v in doc["vehicles"]:
        dl = float(_truncated(rng, imp.cable_length))
        eg, ea = (float(x) for x in _truncated(rng, np.array([imp.gripper_mass, imp.airframe_mass]), 2))
        v["cable"]["length"] += dl  # drawn for every vehicle, so a hose holder leaves the others' draws unchanged
        if v["gripper"] is not None:
            v["gripper"]["mass"] *= 1 + eg
        v["airframe"]["mass"] *= 1 + ea
        drawn["vehicles"][v["name"]] = {
            "cable_length_m": v["cable"]["length"], "cable_error_m": dl,
            "gripper_mass_kg": v["gripper"]["mass"] if v["gripper"] is not None else None,
            "airframe_mass_kg": v["airframe"]["mass"],
        }  # fmt: skip
    rotor_scale = 1 + _truncated(rng, imp.rotor_thrust, (n, 4))
    for v, scale in zip(doc["vehicles"], rotor_scale, strict=True):
        drawn["vehicles"][v["name"]]["rotor_scale"] = [float(s) for s in scale]
    for p, spec in zip(doc["world"]["payloads"], cfg.world.payloads, strict=True):
        e = float(_truncated(rng, imp.payload_mass))
        p["mass"] = spec.total_mass * (1 + e)
        p["inertia"] = [float(x) * (1 + e) for x in spec.inertia_diagonal]
        drawn["payloads"][p["name"]] = {"mass_kg": p["mass"], "mass_error": e}
    drawn.update(mocap_latency_s=cfg.world.mocap.latency + imp.mocap_latency, mocap_jitter_s=imp.mocap_jitter,
                 gust_sigma_m_s=imp.gust)  # fmt: skip
    true_cfg = FleetConfig.model_validate(doc)
    return TrueLab(true_cfg, rotor_scale, imp.mocap_latency, imp.mocap_jitter, imp.gust, drawn)
