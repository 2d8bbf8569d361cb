"""The lab's 3D scene (groundstation.scene): Foxglove messages that follow Foxglove's own definitions, bodies placed by
their frames, cables drawn between the attachment points and coloured by tension, and readers given only what
changed."""

import json

import foxglove.messages as fm
import jsonschema
import numpy as np
import pytest

from dynamics import so3
from groundstation.missions import schema
from groundstation.scene import foxglove_json as fx
from groundstation.scene.scene import SLACK, TAUT, Scene, mission_scene
from interfaces import wire

# Which Foxglove class each nested field holds: built recursively, so a field name or type that is not Foxglove's
# fails in foxglove-sdk's own constructors.
_NESTED = {
    "deletions": "SceneEntityDeletion", "entities": "SceneEntity", "transforms": "FrameTransform",
    "timestamp": "Timestamp", "lifetime": "Duration", "metadata": "KeyValuePair", "arrows": "ArrowPrimitive",
    "cubes": "CubePrimitive", "spheres": "SpherePrimitive", "cylinders": "CylinderPrimitive", "lines": "LinePrimitive",
    "triangles": "TriangleListPrimitive", "texts": "TextPrimitive", "models": "ModelPrimitive", "pose": "Pose",
    "position": "Vector3", "orientation": "Quaternion", "size": "Vector3", "color": "Color", "colors": "Color",
    "points": "Point3", "translation": "Vector3", "rotation": "Quaternion",
}  # fmt: skip


def _enum(cls_name: str, key: str, value):
    if cls_name == "LinePrimitive" and key == "type":
        t = fm.LinePrimitiveLineType
        return {t.LineStrip.value: t.LineStrip, t.LineLoop.value: t.LineLoop, t.LineList.value: t.LineList}[value]
    if cls_name == "SceneEntityDeletion" and key == "type":
        t = fm.SceneEntityDeletionType
        return {t.MatchingId.value: t.MatchingId, t.All.value: t.All}[value]
    return None


def as_foxglove(cls_name: str, msg: dict):
    kwargs = {}
    for key, value in msg.items():
        enum = _enum(cls_name, key, value)
        if enum is not None:
            kwargs[key] = enum
        elif key in _NESTED and isinstance(value, list):
            kwargs[key] = [as_foxglove(_NESTED[key], v) for v in value]
        elif key in _NESTED and isinstance(value, dict):
            kwargs[key] = as_foxglove(_NESTED[key], value)
        else:
            kwargs[key] = value
    return getattr(fm, cls_name)(**kwargs)


@pytest.fixture(scope="module")
def triangle():
    return schema.load("missions/triangle_cbf.yaml")


def fed_scene(mission, frames: int = 40, magnet: bool = True) -> Scene:
    scene = mission_scene(mission)
    lab = mission.lab
    names = [v.name for v in lab.vehicles] + [f"{v.name}_gripper" for v in lab.vehicles]
    names += [p.name for p in lab.world.payloads]
    rng = np.random.default_rng(1)
    for k in range(frames):
        q = np.array([so3.to_quat(so3.exp(rng.normal(size=3) * 0.2)) for _ in names])
        scene.on_mocap(wire.MocapFrame(k, k * 20_000, names, rng.normal(size=(len(names), 3)), q))
    for v in lab.vehicles:
        nan3 = np.full(3, np.nan)
        flags = wire.FLAG_ARMED | wire.FLAG_LINK | (wire.FLAG_MAGNET if magnet else 0)
        scene.on_state(wire.VehicleState(v.name, 1, 800_000, flags, "centralized", "taut", *[nan3] * 7,
                                         np.ones(3), np.zeros(3), 0.5, 15.2, 80.0))  # fmt: skip
    return scene


def test_every_scene_message_follows_the_foxglove_json_schema_and_foxglove_sdks_definitions(triangle):
    scene = fed_scene(triangle)
    for name, msg in [
        (fx.SCENE_UPDATE, scene.static_update(10**9)),
        (fx.SCENE_UPDATE, scene.dynamic_update(10**9)),
        (fx.FRAME_TRANSFORMS, scene.transforms(10**9)),
        (fx.SCENE_UPDATE, fx.scene_update([], [fx.deletion("cable/q1", 10**9)])),
    ]:
        jsonschema.validate(msg, fx.SCHEMAS[name])
        cls = name.removeprefix("foxglove.")
        assert len(as_foxglove(cls, json.loads(json.dumps(msg))).encode()) > 0
    ids = {e["id"] for e in scene.static_update(0)["entities"] + scene.dynamic_update(0)["entities"]}
    for v in ("q1", "q2", "q3"):
        assert {f"vehicle/{v}", f"cable/{v}", f"gripper/{v}", f"delta/{v}", f"trail/{v}"} <= ids
    assert {"payload/triangle", "ground"} <= ids


def test_a_message_that_breaks_the_schema_is_caught():
    bad = fx.scene_update([fx.entity("x", 0, cubes=[fx.cube((1, 1, 1), fx.color(2.0, 0, 0))])])  # r > 1
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, fx.SCHEMAS[fx.SCENE_UPDATE])


def test_each_body_frame_is_placed_where_mocap_saw_it_with_foxgloves_quaternion_order(triangle):
    scene = mission_scene(triangle)
    q = so3.to_quat(so3.from_euler_zyx(0.1, -0.2, 1.3))
    scene.on_mocap(wire.MocapFrame(0, 5, ["q2"], np.array([[1.0, -2.0, 3.0]]), q[None, :]))
    (tf,) = scene.transforms(5000)["transforms"]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "q2")
    assert (tf["translation"]["x"], tf["translation"]["y"], tf["translation"]["z"]) == (1.0, -2.0, 3.0)
    r = tf["rotation"]
    np.testing.assert_allclose([r["w"], r["x"], r["y"], r["z"]], q)


def test_the_cable_runs_from_the_vehicles_attachment_to_the_grippers_top_and_is_taut_by_tension(triangle):
    scene = mission_scene(triangle)
    v = triangle.lab.vehicles[0]
    R = so3.from_euler_zyx(0.3, 0.0, 0.0)
    x_Q, x_G = np.array([0.0, 0.0, 2.0]), np.array([0.1, 0.0, 1.2])
    scene.on_mocap(wire.MocapFrame(0, 0, [v.name, f"{v.name}_gripper"], np.array([x_Q, x_G]),
                                   np.array([so3.to_quat(R), (1.0, 0, 0, 0)])))  # fmt: skip

    def cable(tension):
        truth = wire.Truth(1, 0, [], *[np.zeros((0, k)) for k in (3, 4, 3, 3)], [v.name], np.zeros((1, 4)),
                           np.array([0.8]), np.array([tension]), np.array([True]), np.array([True]), [""])  # fmt: skip
        scene.on_truth(truth)
        return next(e for e in scene.dynamic_update(0)["entities"] if e["id"] == f"cable/{v.name}")["lines"][0]

    line = cable(3.0)
    start = [line["points"][0][k] for k in "xyz"]
    end = [line["points"][1][k] for k in "xyz"]
    np.testing.assert_allclose(start, x_Q + R @ np.array(v.cable.attachment), atol=1e-12)
    np.testing.assert_allclose(end, x_G + np.array(v.gripper_attachment), atol=1e-12)
    assert line["color"] == TAUT
    assert cable(0.0)["color"] == SLACK


def test_a_reader_that_keeps_what_it_was_given_gets_a_gripper_again_only_when_its_magnet_changes(triangle):
    scene = fed_scene(triangle)
    given: dict = {}
    first = {e["id"] for e in scene.dynamic_update(0, given=given)["entities"]}
    again = {e["id"] for e in scene.dynamic_update(0, given=given)["entities"]}
    assert "gripper/q1" in first and "gripper/q1" not in again
    assert "cable/q1" in again  # it moves with both bodies: always given
    scene.status["q1"].magnet = False
    assert "gripper/q1" in {e["id"] for e in scene.dynamic_update(0, given=given)["entities"]}


def test_the_panel_reports_mode_armed_battery_and_the_current_step(triangle):
    scene = fed_scene(triangle)
    scene.on_step({"t": 3.0, "index": "4", "kind": "carry", "label": "carry triangle", "outcome": "running",
                   "message": ""})  # fmt: skip
    panel = scene.panel()
    q1 = panel["vehicles"]["q1"]
    assert (q1["mode"], q1["armed"], q1["battery_v"], q1["battery_pct"], q1["magnet"]) == (
        "centralized", True, 15.2, 80.0, True)  # fmt: skip
    assert panel["step"]["label"] == "carry triangle"


def test_a_planned_step_is_drawn_through_every_node_of_its_plans_payload_path():
    mission = schema.load("missions/planned_carry.yaml")
    (plan,) = mission.plans.values()
    entities = {e["id"]: e for e in mission_scene(mission).static_update(0)["entities"]}
    points = entities["plan/0"]["lines"][0]["points"]
    drawn = np.array([[p[k] for k in "xyz"] for p in points])
    assert drawn.shape == (plan.x_L.shape[1], 3) and plan.x_L.shape[1] > 10
    np.testing.assert_allclose(drawn, plan.x_L[0])  # the positions, node by node
