"""A real lab's imperfections (fleet/imperfections.py): drawn from the seed, bounded, simulated by the world and
unknown to the ground station; a fleet file without them is the listed lab, noise stream and all."""

from __future__ import annotations

import numpy as np
import pytest

from fleet import imperfections
from fleet.config import FleetConfig, Mocap
from fleet.faults import FaultEngine
from fleet.mocap import MocapEmulator
from fleet.physics import FIRMWARE_STEP, LabPhysics
from interfaces import lab

DOC = {
    "vehicles": [{"name": "q1", "initial": {"position": [0, 0, 0.03]}},
                 {"name": "q2", "initial": {"position": [1, 0, 0.03]}}],
    "world": {"payloads": [{"name": "cube", "shape": "cube", "initial": {"position": [2, 0, 0.05]}}]},
}  # fmt: skip


def fleet(seed: int, section: dict | None = None) -> FleetConfig:
    world = {**DOC["world"], **({"imperfections": section} if section is not None else {})}
    return FleetConfig.model_validate({**DOC, "world": world, "seed": seed})


def test_without_the_section_the_world_simulates_the_lab_as_listed():
    cfg = fleet(3)
    true = imperfections.realise(cfg)
    assert true.cfg is cfg and np.all(true.rotor_scale == 1.0) and not true.drawn
    assert (true.mocap_latency, true.mocap_jitter, true.gust) == (0.0, 0.0, 0.0)


def test_the_draws_follow_the_seed_and_stay_within_two_sigma():
    a, b, other = (imperfections.realise(fleet(s, {})) for s in (5, 5, 6))
    assert a.drawn == b.drawn and a.drawn != other.drawn
    sig = fleet(0, {}).world.imperfections
    for s in range(40):
        t = imperfections.realise(fleet(s, {}))
        for v, listed in zip(t.cfg.vehicles, fleet(s).vehicles, strict=True):
            assert abs(v.cable.length - listed.cable.length) <= 2 * sig.cable_length + 1e-12
            assert abs(v.gripper.mass / listed.gripper.mass - 1) <= 2 * sig.gripper_mass + 1e-12
            assert abs(v.airframe.mass / listed.airframe.mass - 1) <= 2 * sig.airframe_mass + 1e-12
        assert np.all(np.abs(t.rotor_scale - 1) <= 2 * sig.rotor_thrust + 1e-12)
        p = t.cfg.world.payloads[0]
        assert abs(p.total_mass / 0.15 - 1) <= 2 * sig.payload_mass + 1e-9
    spread = np.std([imperfections.realise(fleet(s, {})).rotor_scale for s in range(200)])
    assert 0.8 * sig.rotor_thrust < spread < sig.rotor_thrust  # a normal truncated at 2σ has σ 0.88 of its own


def test_the_ground_station_reads_the_listed_lab_and_the_physics_the_drawn_one():
    cfg = fleet(7, {})
    true = imperfections.realise(cfg)
    believed = lab.Lab.model_validate(cfg.model_dump())  # what the ground station's reader keeps of the file
    ph = LabPhysics(true.cfg, rotor_scale=true.rotor_scale)
    assert believed.vehicles[0].cable.length == 0.8
    assert ph.cable_length[0] == true.cfg.vehicles[0].cable.length != 0.8
    assert ph.model.body("cube").mass[0] == pytest.approx(true.cfg.world.payloads[0].total_mass)
    assert ph.model.body("cube").mass[0] != pytest.approx(believed.world.payloads[0].total_mass)
    np.testing.assert_array_equal(ph.efficiency, true.rotor_scale)
    ph.set_motor_efficiency(0, 2, 0.5)  # a motor fault scales the rotor as it is
    assert ph.efficiency[0, 2] == pytest.approx(0.5 * true.rotor_scale[0, 2])


def test_a_zero_sized_section_changes_nothing_the_world_draws():
    listed, zero = fleet(2), fleet(2, dict.fromkeys(
        ("cable_length", "payload_mass", "gripper_mass", "airframe_mass", "rotor_thrust", "mocap_latency",
         "mocap_jitter", "gust"), 0.0))  # fmt: skip
    a, b = LabPhysics(listed), LabPhysics(imperfections.realise(zero).cfg)
    np.testing.assert_array_equal(a.gyro_bias, b.gyro_bias)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state


def test_mocap_jitter_keeps_frames_in_order_around_the_lab_latency():
    cfg = Mocap(rate=100.0, latency=0.005, position_noise=0.0, attitude_noise_deg=0.0)
    mocap = MocapEmulator(cfg, ["a"], np.random.default_rng(1), extra_latency=0.005, jitter=0.002)
    delays, last = [], -1.0
    for k in range(40000):
        t = k * FIRMWARE_STEP
        mocap.sample_if_due(t, np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
        for f in mocap.due(t):
            assert f.stamp_us * 1e-6 > last  # in order
            last = f.stamp_us * 1e-6
            delays.append(t - last)
    delays = np.array(delays)
    assert abs(delays.mean() - 0.0106) < 0.001  # 10 ms, + half a firmware step of publication granularity
    assert 0.0015 < delays.std() < 0.0025


def test_ambient_gusts_push_every_body_with_drag_in_still_air():
    cfg = fleet(1, {})
    true = imperfections.realise(cfg)
    ph = LabPhysics(true.cfg, rotor_scale=true.rotor_scale)
    engine = FaultEngine(ph, MocapEmulator(cfg.world.mocap, cfg.body_names(), ph.rng), [], ph.rng, true.gust)
    forces = []
    for k in range(4000):
        engine.update(k * FIRMWARE_STEP, FIRMWARE_STEP)
        forces.append(ph.external_force[ph.model.body("q1").id].copy())
    forces = np.array(forces)
    assert np.abs(forces).max() > 1e-4  # N: the gust's drag on the quadrotor at rest
    still = LabPhysics(true.cfg, rotor_scale=true.rotor_scale)
    calm = FaultEngine(still, MocapEmulator(cfg.world.mocap, cfg.body_names(), still.rng), [], still.rng, 0.0)
    calm.update(0.0, FIRMWARE_STEP)
    assert not still.external_force.any()
