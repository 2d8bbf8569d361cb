"""Foxglove's scene messages in their JSON encoding: ``foxglove.SceneUpdate`` and ``foxglove.FrameTransforms``, the
JSON Schemas an MCAP channel carries for them, and small constructors for the parts this project draws.

Written from the message definitions Foxglove publishes (docs.foxglove.dev, "Message schemas"): field names and
types as there, times as ``{sec, nsec}``, colours RGBA in [0, 1], quaternions (x, y, z, w) — Foxglove's order, not
this project's (w, x, y, z): :func:`pose` converts. Foxglove's 3D panel recognises a channel by the schema *name*
(``foxglove.SceneUpdate``), so the names must be exactly these. Every message built here carries every field of its
type (empty lists where nothing is drawn), so a strict reader finds nothing missing.

Lengths in m, frames as named by the lab's bodies (``world`` is the fixed frame, ENU z up).
"""

from __future__ import annotations

SCENE_UPDATE = "foxglove.SceneUpdate"
FRAME_TRANSFORMS = "foxglove.FrameTransforms"

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2  # LinePrimitive.type
DELETE_MATCHING_ID, DELETE_ALL = 0, 1  # SceneEntityDeletion.type

# --- JSON Schemas -------------------------------------------------------------------------------------------------


def _obj(title: str, properties: dict) -> dict:
    return {"title": title, "type": "object", "properties": properties, "required": list(properties)}


def _array(items: dict) -> dict:
    return {"type": "array", "items": items}


_NUM = {"type": "number"}
_INT = {"type": "integer", "minimum": 0}
_BOOL = {"type": "boolean"}
_STR = {"type": "string"}
_TIME = _obj("time", {"sec": _INT, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_DURATION = _obj("duration", {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0,
                                                                   "maximum": 999_999_999}})  # fmt: skip
_VECTOR3 = _obj("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM})
_POINT3 = _obj("foxglove.Point3", {"x": _NUM, "y": _NUM, "z": _NUM})
_QUATERNION = _obj("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_POSE = _obj("foxglove.Pose", {"position": _VECTOR3, "orientation": _QUATERNION})
_UNIT = {"type": "number", "minimum": 0, "maximum": 1}
_COLOR = _obj("foxglove.Color", {"r": _UNIT, "g": _UNIT, "b": _UNIT, "a": _UNIT})
_KEY_VALUE = _obj("foxglove.KeyValuePair", {"key": _STR, "value": _STR})

_ARROW = _obj("foxglove.ArrowPrimitive", {
    "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM, "head_diameter": _NUM,
    "color": _COLOR,
})  # fmt: skip
_CUBE = _obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VECTOR3, "color": _COLOR})
_SPHERE = _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VECTOR3, "color": _COLOR})
_CYLINDER = _obj("foxglove.CylinderPrimitive", {
    "pose": _POSE, "size": _VECTOR3, "bottom_scale": _NUM, "top_scale": _NUM, "color": _COLOR,
})  # fmt: skip
_LINE = _obj("foxglove.LinePrimitive", {
    "type": {"type": "integer", "enum": [LINE_STRIP, LINE_LOOP, LINE_LIST]}, "pose": _POSE, "thickness": _NUM,
    "scale_invariant": _BOOL, "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR),
    "indices": _array(_INT),
})  # fmt: skip
_TRIANGLES = _obj("foxglove.TriangleListPrimitive", {
    "pose": _POSE, "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR), "indices": _array(_INT),
})  # fmt: skip
_TEXT = _obj("foxglove.TextPrimitive", {
    "pose": _POSE, "billboard": _BOOL, "font_size": _NUM, "scale_invariant": _BOOL, "color": _COLOR, "text": _STR,
})  # fmt: skip
_MODEL = _obj("foxglove.ModelPrimitive", {
    "pose": _POSE, "scale": _VECTOR3, "color": _COLOR, "override_color": _BOOL, "url": _STR, "media_type": _STR,
    "data": _STR,
})  # fmt: skip
_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": _STR, "id": _STR, "lifetime": _DURATION, "frame_locked": _BOOL,
    "metadata": _array(_KEY_VALUE), "arrows": _array(_ARROW), "cubes": _array(_CUBE), "spheres": _array(_SPHERE),
    "cylinders": _array(_CYLINDER), "lines": _array(_LINE), "triangles": _array(_TRIANGLES),
    "texts": _array(_TEXT), "models": _array(_MODEL),
})  # fmt: skip
_DELETION = _obj("foxglove.SceneEntityDeletion", {
    "timestamp": _TIME, "type": {"type": "integer", "enum": [DELETE_MATCHING_ID, DELETE_ALL]}, "id": _STR,
})  # fmt: skip
_FRAME_TRANSFORM = _obj("foxglove.FrameTransform", {
    "timestamp": _TIME, "parent_frame_id": _STR, "child_frame_id": _STR, "translation": _VECTOR3,
    "rotation": _QUATERNION,
})  # fmt: skip

SCHEMAS: dict[str, dict] = {
    SCENE_UPDATE: {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        **_obj(SCENE_UPDATE, {"deletions": _array(_DELETION), "entities": _array(_ENTITY)}),
        "description": "An update to the entities displayed in a 3D scene",
    },
    FRAME_TRANSFORMS: {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        **_obj(FRAME_TRANSFORMS, {"transforms": _array(_FRAME_TRANSFORM)}),
        "description": "A list of transforms between reference frames",
    },
}

# --- constructors -------------------------------------------------------------------------------------------------

IDENTITY = (1.0, 0.0, 0.0, 0.0)  # (w, x, y, z)


def timestamp(t_ns: int) -> dict:
    return {"sec": int(t_ns) // 1_000_000_000, "nsec": int(t_ns) % 1_000_000_000}


def vector3(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def pose(position=(0.0, 0.0, 0.0), quaternion=IDENTITY) -> dict:
    """A pose from a position [m] and this project's quaternion (w, x, y, z)."""
    w, x, y, z = quaternion
    return {"position": vector3(position), "orientation": {"x": float(x), "y": float(y), "z": float(z),
                                                           "w": float(w)}}  # fmt: skip


def color(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def cube(size, rgba: dict, position=(0.0, 0.0, 0.0), quaternion=IDENTITY) -> dict:
    return {"pose": pose(position, quaternion), "size": vector3(size), "color": rgba}


def sphere(diameter: float, rgba: dict, position=(0.0, 0.0, 0.0)) -> dict:
    return {"pose": pose(position), "size": vector3((diameter, diameter, diameter)), "color": rgba}


def cylinder(diameter: float, height: float, rgba: dict, position=(0.0, 0.0, 0.0), quaternion=IDENTITY) -> dict:
    return {"pose": pose(position, quaternion), "size": vector3((diameter, diameter, height)), "bottom_scale": 1.0,
            "top_scale": 1.0, "color": rgba}  # fmt: skip


def arrow(length: float, diameter: float, rgba: dict, position=(0.0, 0.0, 0.0), quaternion=IDENTITY) -> dict:
    """An arrow along the pose's +x."""
    return {"pose": pose(position, quaternion), "shaft_length": 0.7 * length, "shaft_diameter": diameter,
            "head_length": 0.3 * length, "head_diameter": 2.5 * diameter, "color": rgba}  # fmt: skip


def line(points, rgba: dict, thickness: float = 0.01, kind: int = LINE_STRIP) -> dict:
    """A line through ``points`` [m] (an (n, 3) array or list), in the entity's frame."""
    return {"type": kind, "pose": pose(), "thickness": thickness, "scale_invariant": False,
            "points": [vector3(p) for p in points], "color": rgba, "colors": [], "indices": []}  # fmt: skip


def text(label: str, rgba: dict, position=(0.0, 0.0, 0.0), size: float = 0.08) -> dict:
    return {"pose": pose(position), "billboard": True, "font_size": size, "scale_invariant": False, "color": rgba,
            "text": label}  # fmt: skip


def entity(entity_id: str, t_ns: int, frame_id: str = "world", frame_locked: bool = False, metadata=None,
           **primitives) -> dict:  # fmt: skip
    """A scene entity; ``primitives`` are the lists by kind (cubes=[…], lines=[…], …); lifetime 0: it stays until it
    is replaced (an entity of the same id) or deleted."""
    e = {"timestamp": timestamp(t_ns), "frame_id": frame_id, "id": entity_id, "lifetime": {"sec": 0, "nsec": 0},
         "frame_locked": frame_locked,
         "metadata": [{"key": str(k), "value": str(v)} for k, v in (metadata or {}).items()]}  # fmt: skip
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[kind] = primitives.pop(kind, [])
    if primitives:
        raise TypeError(f"unknown primitive kinds {sorted(primitives)}")
    return e


def scene_update(entities: list[dict], deletions: list[dict] | None = None) -> dict:
    return {"deletions": deletions or [], "entities": entities}


def deletion(entity_id: str, t_ns: int) -> dict:
    return {"timestamp": timestamp(t_ns), "type": DELETE_MATCHING_ID, "id": entity_id}


def frame_transform(child: str, t_ns: int, position, quaternion, parent: str = "world") -> dict:
    """The transform placing frame ``child`` in ``parent``: ``position`` [m] and quaternion (w, x, y, z)."""
    p = pose(position, quaternion)
    return {"timestamp": timestamp(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": p["position"], "rotation": p["orientation"]}  # fmt: skip
