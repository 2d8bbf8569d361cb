"""Foxglove scene messages drawn in a viser scene: the live view's and the replay's renderer.

Each body frame of ``foxglove.FrameTransforms`` is a viser frame node ``/frames/<body>``; a ``foxglove.SceneUpdate``
entity locked to a body's frame is drawn under that node (so the frame moves it), any other under ``/world``.
Every entity's primitives become viser nodes ``<entity>/<kind><k>``: cubes boxes, spheres icospheres, cylinders
cylinders, arrows a shaft segment, lines line segments, triangle lists meshes, texts labels. An entity given again
with the same primitives but new points or colours is updated in place (a cable, 25–50 times a second); one whose
primitives changed otherwise is drawn anew.

Positions m, world ENU; viser's quaternions are (w, x, y, z), as this project's; Foxglove's are (x, y, z, w).
"""

from __future__ import annotations

import numpy as np

from groundstation.scene import foxglove_json as fx


def _rgb(c: dict) -> tuple[int, int, int]:
    return (round(255 * c["r"]), round(255 * c["g"]), round(255 * c["b"]))


def _opacity(c: dict) -> float | None:
    return None if c["a"] >= 1.0 else float(c["a"])


def _position(pose: dict) -> tuple[float, float, float]:
    p = pose["position"]
    return (p["x"], p["y"], p["z"])


def _wxyz(pose: dict) -> tuple[float, float, float, float]:
    q = pose["orientation"]
    return (q["w"], q["x"], q["y"], q["z"])


def _segments(line: dict) -> np.ndarray:
    """A LinePrimitive's points as viser's (n, 2, 3) segments."""
    pts = np.array([(p["x"], p["y"], p["z"]) for p in line["points"]], dtype=float).reshape(-1, 3)
    if line["type"] == fx.LINE_LIST:
        return pts[: len(pts) // 2 * 2].reshape(-1, 2, 3)
    if line["type"] == fx.LINE_LOOP and len(pts) > 1:
        pts = np.vstack([pts, pts[:1]])
    if len(pts) < 2:
        return np.zeros((0, 2, 3))
    return np.stack([pts[:-1], pts[1:]], axis=1)


def _shape(entity: dict) -> tuple:
    """What must match for an entity to be updated in place: its frame, the count of each kind and the lines'
    types (a label's text is updated in place: a label drawn anew leaves viser's old one behind, seen)."""
    return (entity["frame_id"], entity["frame_locked"], *(len(entity[k]) for k in _KINDS),
            tuple(line["type"] for line in entity["lines"]))  # fmt: skip


_KINDS = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts")


class ViserRenderer:
    """Keeps a viser server's scene equal to the Foxglove messages it is given."""

    def __init__(self, server):
        self.scene = server.scene
        self.frames: dict[str, object] = {}  # body → viser frame handle
        self.entities: dict[str, tuple[tuple, list]] = {}  # entity id → (shape, handles)
        self._poses: dict[str, tuple] = {}  # body → the pose its frame was last given

    # --- messages ---------------------------------------------------------------------------------------------
    def transforms(self, message: dict) -> None:
        """A ``foxglove.FrameTransforms``: move each body's frame."""
        for tf in message["transforms"]:
            t, r = tf["translation"], tf["rotation"]
            pose = (t["x"], t["y"], t["z"], r["w"], r["x"], r["y"], r["z"])
            if self._poses.get(tf["child_frame_id"]) == pose:  # a body at rest: nothing to send
                continue
            self._poses[tf["child_frame_id"]] = pose
            frame = self._frame(tf["child_frame_id"])
            frame.position, frame.wxyz = pose[:3], pose[3:]

    def update(self, message: dict) -> None:
        """A ``foxglove.SceneUpdate``: deletions first, then each entity added, replaced or updated."""
        for d in message["deletions"]:
            if d["type"] == fx.DELETE_ALL:
                for entity_id in list(self.entities):
                    self._remove(entity_id)
            else:
                self._remove(d["id"])
        for e in message["entities"]:
            self.entity(e)

    def entity(self, e: dict) -> None:
        shape = _shape(e)
        known = self.entities.get(e["id"])
        if known is not None and known[0] == shape:
            self._restyle(e, known[1])
            return
        if known is not None:
            self._remove(e["id"])
        self.entities[e["id"]] = (shape, self._draw(e))

    # --- nodes ------------------------------------------------------------------------------------------------
    def _frame(self, body: str):
        frame = self.frames.get(body)
        if frame is None:
            frame = self.frames[body] = self.scene.add_frame(f"/frames/{body}", show_axes=False)
        return frame

    def _root(self, e: dict) -> str:
        if e["frame_locked"] and e["frame_id"] != "world":
            self._frame(e["frame_id"])
            return f"/frames/{e['frame_id']}/{e['id']}"
        return f"/world/{e['id']}"

    def _draw(self, e: dict) -> list:
        s, root, handles = self.scene, self._root(e), []
        for k, c in enumerate(e["cubes"]):
            size = c["size"]
            handles.append(s.add_box(f"{root}/cube{k}", _rgb(c["color"]), (size["x"], size["y"], size["z"]),
                                     opacity=_opacity(c["color"]), wxyz=_wxyz(c["pose"]),
                                     position=_position(c["pose"])))  # fmt: skip
        for k, c in enumerate(e["spheres"]):
            handles.append(s.add_icosphere(f"{root}/sphere{k}", c["size"]["x"] / 2, _rgb(c["color"]), subdivisions=2,
                                           opacity=_opacity(c["color"]), position=_position(c["pose"])))  # fmt: skip
        for k, c in enumerate(e["cylinders"]):
            handles.append(s.add_cylinder(f"{root}/cylinder{k}", c["size"]["x"] / 2, c["size"]["z"],
                                          _rgb(c["color"]), opacity=_opacity(c["color"]), wxyz=_wxyz(c["pose"]),
                                          position=_position(c["pose"])))  # fmt: skip
        for k, a in enumerate(e["arrows"]):
            length = a["shaft_length"] + a["head_length"]
            seg = np.array([[[0.0, 0.0, 0.0], [length, 0.0, 0.0]]])
            handles.append(s.add_line_segments(f"{root}/arrow{k}", seg, _rgb(a["color"]),
                                               thickness=a["shaft_diameter"] * 3, wxyz=_wxyz(a["pose"]),
                                               position=_position(a["pose"])))  # fmt: skip
        for k, line in enumerate(e["lines"]):
            handles.append(s.add_line_segments(f"{root}/line{k}", _segments(line), _rgb(line["color"]),
                                               thickness=line["thickness"]))  # fmt: skip
        for k, t in enumerate(e["triangles"]):
            verts = np.array([(p["x"], p["y"], p["z"]) for p in t["points"]], dtype=float)
            faces = np.arange(len(verts) // 3 * 3).reshape(-1, 3)
            handles.append(s.add_mesh_simple(f"{root}/mesh{k}", verts, faces, color=_rgb(t["color"]),
                                             side="double", position=_position(t["pose"])))  # fmt: skip
        for k, t in enumerate(e["texts"]):
            handles.append(s.add_label(f"{root}/text{k}", t["text"], position=_position(t["pose"]),
                                       anchor="bottom-center"))  # fmt: skip
        return handles

    def _restyle(self, e: dict, handles: list) -> None:
        """Same primitives: move and recolour them in place (what a cable or a reference needs every frame)."""
        it = iter(handles)
        for c in e["cubes"]:
            h = next(it)
            h.color, h.position, h.wxyz = _rgb(c["color"]), _position(c["pose"]), _wxyz(c["pose"])
        for c in e["spheres"]:
            h = next(it)
            h.color, h.position = _rgb(c["color"]), _position(c["pose"])
        for c in e["cylinders"]:
            h = next(it)
            h.color, h.position = _rgb(c["color"]), _position(c["pose"])
        for _a in e["arrows"]:
            next(it)
        for line in e["lines"]:
            h = next(it)
            seg = _segments(line)
            h.points, h.colors = seg, np.broadcast_to(np.array(_rgb(line["color"]), np.uint8), seg.shape).copy()
        for _t in e["triangles"]:
            next(it)
        for t in e["texts"]:
            h = next(it)
            h.text, h.position = t["text"], _position(t["pose"])

    def _remove(self, entity_id: str) -> None:
        known = self.entities.pop(entity_id, None)
        if known is not None:
            for h in known[1]:
                h.remove()


def panel_markdown(panel: dict) -> str:
    """The side panel (groundstation.scene.Scene.panel) as markdown: the step, then a table of the vehicles."""
    step = panel.get("step")
    lines = [f"**t = {panel['t']:.1f} s**"]
    if step:
        lines.append(f"**step {step['index']}** {step['label']} — *{step['outcome']}*"
                     + (f": {step['message']}" if step.get("message") else ""))  # fmt: skip
    lines += ["", "| vehicle | mode | armed | link | battery | cable | magnet | error |", "|---" * 8 + "|"]
    for name, v in panel["vehicles"].items():
        battery = "—"
        if v["battery_v"] is not None:
            battery = f"{v['battery_v']:.1f} V" + (f" {v['battery_pct']:.0f} %" if v["battery_pct"] is not None else "")
        cable = v["cable"] + (f" {v['tension_n']:.1f} N" if v.get("tension_n") is not None else "")
        error = f"{100 * v['error_m']:.0f} cm" if v["error_m"] is not None else "—"
        dead = " (dead)" if v.get("alive") is False else ""
        lines.append(f"| {name}{dead} | {v['mode']} | {'yes' if v['armed'] else 'no'} | {'up' if v['link'] else '—'} "
                     f"| {battery} | {cable} | {'on' if v['magnet'] else 'off'} | {error} |")  # fmt: skip
    return "\n".join(lines)
