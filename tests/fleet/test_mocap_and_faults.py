"""Emulated mocap statistics and latency; faults acting on the physics."""

import math

import numpy as np

from dynamics import so3
from fleet.config import FleetConfig, Mocap
from fleet.faults import FaultEngine
from fleet.mocap import MocapEmulator
from fleet.physics import FIRMWARE_STEP, LabPhysics


def test_mocap_noise_has_zero_mean_and_the_configured_spread():
    cfg = Mocap(rate=100.0, position_noise=0.002, attitude_noise_deg=0.5, latency=0.0)
    mocap = MocapEmulator(cfg, ["a"], np.random.default_rng(3))
    p_true = np.array([[1.0, -2.0, 0.5]])
    q_true = so3.to_quat(so3.exp(np.array([0.3, -0.1, 0.7])))[None, :]
    errs_p, errs_att = [], []
    for k in range(5000):
        assert mocap.sample_if_due(k * 0.01, p_true, q_true)
        (frame,) = mocap.due(k * 0.01)
        errs_p.append(frame.positions[0] - p_true[0])
        R_err = so3.from_quat(q_true[0]).T @ so3.from_quat(frame.quaternions[0])
        errs_att.append(so3.log(R_err))
    errs_p, errs_att = np.array(errs_p), np.array(errs_att)
    np.testing.assert_allclose(errs_p.mean(axis=0), 0.0, atol=3 * 0.002 / math.sqrt(5000))
    np.testing.assert_allclose(errs_p.std(axis=0), 0.002, rtol=0.1)
    np.testing.assert_allclose(errs_att.std(axis=0), math.radians(0.5), rtol=0.1)


def test_mocap_frames_appear_exactly_the_configured_latency_after_measurement():
    cfg = Mocap(rate=100.0, latency=0.0125, position_noise=0.0, attitude_noise_deg=0.0)
    mocap = MocapEmulator(cfg, ["a"], np.random.default_rng(0))
    published = []
    for k in range(800):
        t = k * FIRMWARE_STEP
        mocap.sample_if_due(t, np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
        published += [(t, f.stamp_us * 1e-6) for f in mocap.due(t)]
    delays = np.array([pub - stamp for pub, stamp in published])
    np.testing.assert_allclose(delays, 0.0125, atol=1e-9)
    np.testing.assert_allclose(np.diff([s for _, s in published]), 0.01, atol=1e-9)


def test_dropout_probability_and_dropout_windows():
    mocap = MocapEmulator(Mocap(dropout=0.2, latency=0.0), ["a", "b"], np.random.default_rng(1))
    seen = 0
    for k in range(2000):
        mocap.sample_if_due(k * 0.01, np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))
        seen += sum(len(f.names) for f in mocap.due(k * 0.01))
    assert abs(seen / 4000 - 0.8) < 0.03
    mocap = MocapEmulator(Mocap(latency=0.0), ["a", "b"], np.random.default_rng(1))
    mocap.block(["b"], until=0.5)
    names = []
    for k in range(100):
        mocap.sample_if_due(k * 0.01, np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))
        names += [(k * 0.01, f.names) for f in mocap.due(k * 0.01)]
    assert all(n == ["a"] for t, n in names if t < 0.5) and all(n == ["a", "b"] for t, n in names if t >= 0.5)


def test_a_degrade_window_loses_its_fraction_of_its_bodies_frames_and_delays_every_frame_while_it_lasts():
    cfg = Mocap(rate=100.0, latency=0.0, position_noise=0.0, attitude_noise_deg=0.0)
    mocap = MocapEmulator(cfg, ["a", "b"], np.random.default_rng(2))
    mocap.degrade(["b"], fraction=0.5, latency=0.03, until=10.0)
    seen, delays = {"a": 0, "b": 0}, []
    for k in range(1400):  # 14 s at 100 Hz: 10 s degraded, then 4 s as before
        t = k * 0.01
        mocap.sample_if_due(t, np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))
        for f in mocap.due(t):
            delays.append((t, t - f.stamp_us * 1e-6))
            if f.stamp_us < 10_000_000:
                for name in f.names:
                    seen[name] += 1
    assert seen["a"] == 1000 and abs(seen["b"] / 1000 - 0.5) < 0.05  # only b's frames are lost
    assert all(abs(d - 0.03) < 1e-9 for t, d in delays if 0.05 < t < 10.0)  # 30 ms late while it lasts
    assert all(abs(d) < 1e-9 for t, d in delays if t > 10.1)  # and on time after
    assert all(-1e-9 < d <= 0.03 + 1e-9 for t, d in delays if 10.0 <= t <= 10.1)  # the hand-over: never early


def _lab():
    cfg = FleetConfig.model_validate(
        {
            "vehicles": [{"name": "q1", "initial": {"position": [0, 0, 2.0]}}],
            "world": {"payloads": [{"name": "cube", "shape": "cube", "initial": {"position": [2, 0, 0.05]}}]},
            "seed": 5,
        }
    )
    ph = LabPhysics(cfg)
    engine = FaultEngine(ph, MocapEmulator(cfg.world.mocap, cfg.body_names(), ph.rng), [], ph.rng)
    return ph, engine


def _fly(ph, engine, seconds, command):
    for _ in range(round(seconds / FIRMWARE_STEP)):
        engine.update(ph.time, FIRMWARE_STEP)
        ph.set_command(0, np.full(4, command), False)
        ph.step()


def test_push_fault_moves_the_body_by_its_impulse():
    ph, engine = _lab()
    ok, _ = engine.request("push", {"target": "cube", "force": [3.0, 0.0, 0.0], "duration": 0.2}, ph.time)
    assert ok
    _fly(ph, engine, 0.2, 0.0)
    # 0.6 N·s on a 150 g cube resting on the ground with friction: it must have moved along +x.
    assert ph.data.xpos[ph.payload_body[0], 0] > 2.0 + 0.005


def test_motor_failure_and_added_mass_change_what_hover_needs():
    for fault, spec in [
        ("motor", {"target": "q1", "motor": 1, "efficiency": 0.0}),
        ("added_mass", {"target": "q1", "mass": 0.3, "offset": [0.05, 0.0, 0.0]}),
    ]:
        ph, engine = _lab()
        hover = ph.hover_command(0, extra_mass=ph.cfg.vehicles[0].gripper.mass)
        ph.spin_up(0, np.full(4, hover))
        assert engine.request(fault, spec, ph.time)[0]
        _fly(ph, engine, 0.5, hover)
        R = ph.data.xmat[ph.body[0]].reshape(3, 3)
        assert ph.data.xpos[ph.body[0], 2] < 1.95 or R[2, 2] < 0.99, fault  # it sinks or tips over


def test_wind_pushes_the_vehicle_downwind_and_bad_requests_are_refused():
    ph, engine = _lab()
    hover = ph.hover_command(0, extra_mass=ph.cfg.vehicles[0].gripper.mass)
    ph.spin_up(0, np.full(4, hover))
    assert engine.request("wind", {"velocity": [4.0, 0.0, 0.0], "gust": 0.5}, ph.time)[0]
    _fly(ph, engine, 1.0, hover)
    assert ph.data.xpos[ph.body[0], 0] > 0.01
    ok, message = engine.request("push", {"target": "nobody", "force": [1, 0, 0], "duration": 1}, ph.time)
    assert not ok and "nobody" in message
    ok, message = engine.request("push", {"target": "cube"}, ph.time)
    assert not ok and "force" in message


def test_late_replies_draw_the_asked_fraction_of_steps_for_their_duration_and_only_for_their_vehicle():
    ph, engine = _lab()
    assert engine.request("late_replies", {"target": "q1", "fraction": 0.24, "duration": 2.0}, ph.time)[0]
    engine.update(ph.time, FIRMWARE_STEP)
    late = []
    for k in range(2400):  # 3 s: the fault lasts the first 2
        late.append(engine.late_vehicles(k * FIRMWARE_STEP))
    during, after = late[:1600], late[1600:]
    fraction = sum(1 for x in during if x == [0]) / len(during)
    assert abs(fraction - 0.24) < 0.04, fraction  # 1600 draws: σ ≈ 1.1 %
    assert not any(after)
    ok, message = engine.request("late_replies", {"target": "cube", "fraction": 0.5}, ph.time)
    assert not ok and "no vehicle named 'cube'" in message
    ok, message = engine.request("late_replies", {"target": "q1"}, ph.time)
    assert not ok and "fraction" in message
