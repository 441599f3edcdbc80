"""Episode logs: one MCAP file per episode, in Foxglove's well-known schemas.

:func:`write_episode_log` turns an :class:`~sigp_torch.sim.harness.EpisodeResult`
into an MCAP file (the ``mcap`` package) that Foxglove opens as it is. Messages
are JSON (message encoding ``json``; schema encoding ``jsonschema``) under the
schema names Foxglove recognises (``foxglove.PoseInFrame``,
``foxglove.PosesInFrame``, ``foxglove.SceneUpdate``). Everything is in the
frame ``world`` (x, y in metres, z up, z = 0 for the floor); the log time of a
message is the episode time in nanoseconds (state ``k`` at ``k * dt``).

Topics (``S`` = the episode's steps, ``S + 1`` states):

``/robot``      foxglove.PoseInFrame, one per state (``S + 1``): the robot's
                position, heading along its last velocity;
``/people``     foxglove.PosesInFrame, one per state: the people present then
                (in index order), heading along their motion;
``/goal``       foxglove.PoseInFrame, one per state: the robot's goal;
``/plan/mean``  foxglove.PosesInFrame, one per planning step with a chosen plan
                (sIGP: every step, ``S``; planners without plans: none): the
                chosen GP mean, times ``t + dt .. t + T dt``, logged at ``t``;
``/plan/tube``  foxglove.SceneUpdate, one per plan with a variance: the 1-sigma
                tube (a disc of radius sigma at each mean point, and the two
                edges mean +- sigma along the path's normal);
``/scene``      foxglove.SceneUpdate, one per state: robot, people (entity ids
                ``person/<index>``), goal, the robot's path so far and the
                current plan's mean, for the 3D panel.

The file's ``episode`` metadata record keeps planner, scenario, index, seed,
status, dt and steps. :func:`read_episode_log` reads a file back.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

__all__ = [
    "FRAME",
    "TOPICS",
    "SCHEMA_NAMES",
    "json_schema",
    "tube_edges",
    "write_episode_log",
    "write_episode_logs",
    "attach_log_paths",
    "log_file_name",
    "read_episode_log",
    "EpisodeLog",
]

FRAME = "world"
SCHEMA_NAMES = {
    "/robot": "foxglove.PoseInFrame",
    "/people": "foxglove.PosesInFrame",
    "/goal": "foxglove.PoseInFrame",
    "/plan/mean": "foxglove.PosesInFrame",
    "/plan/tube": "foxglove.SceneUpdate",
    "/scene": "foxglove.SceneUpdate",
}
TOPICS = tuple(SCHEMA_NAMES)

# ----------------------------------------------------------------------------
# JSON schemas (the fields of Foxglove's well-known messages; times are
# {sec, nsec}, enums integers)
# ----------------------------------------------------------------------------

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}


def _ref(name: str) -> dict:
    return {"$ref": f"#/$defs/{name}"}


def _arr(item: dict) -> dict:
    return {"type": "array", "items": item}


def _obj(**props: dict) -> dict:
    return {"type": "object", "properties": props, "required": list(props)}


def _enum(*values: int) -> dict:
    return {"type": "integer", "enum": list(values)}


_POSE, _COLOR, _P3, _V3 = _ref("Pose"), _ref("Color"), _ref("Point3"), _ref("Vector3")
_DEFS: dict[str, dict] = {
    "Time": _obj(sec={"type": "integer", "minimum": 0}, nsec={"type": "integer", "minimum": 0, "maximum": 999_999_999}),
    "Vector3": _obj(x=_NUM, y=_NUM, z=_NUM),
    "Point3": _obj(x=_NUM, y=_NUM, z=_NUM),
    "Quaternion": _obj(x=_NUM, y=_NUM, z=_NUM, w=_NUM),
    "Pose": _obj(position=_V3, orientation=_ref("Quaternion")),
    "Color": _obj(r=_NUM, g=_NUM, b=_NUM, a=_NUM),
    "KeyValuePair": _obj(key=_STR, value=_STR),
    "ArrowPrimitive": _obj(pose=_POSE, shaft_length=_NUM, shaft_diameter=_NUM, head_length=_NUM,
                           head_diameter=_NUM, color=_COLOR),
    "CubePrimitive": _obj(pose=_POSE, size=_V3, color=_COLOR),
    "SpherePrimitive": _obj(pose=_POSE, size=_V3, color=_COLOR),
    "CylinderPrimitive": _obj(pose=_POSE, size=_V3, bottom_scale=_NUM, top_scale=_NUM, color=_COLOR),
    # type: 0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST
    "LinePrimitive": _obj(type=_enum(0, 1, 2), pose=_POSE, thickness=_NUM, scale_invariant=_BOOL,
                          points=_arr(_P3), color=_COLOR, colors=_arr(_COLOR), indices=_arr(_INT)),
    "TriangleListPrimitive": _obj(pose=_POSE, points=_arr(_P3), color=_COLOR, colors=_arr(_COLOR),
                                  indices=_arr(_INT)),
    "TextPrimitive": _obj(pose=_POSE, billboard=_BOOL, font_size=_NUM, scale_invariant=_BOOL, color=_COLOR,
                          text=_STR),
    "ModelPrimitive": _obj(pose=_POSE, scale=_V3, color=_COLOR, override_color=_BOOL, url=_STR, media_type=_STR,
                           data={"type": "string", "contentEncoding": "base64"}),
    "SceneEntity": _obj(
        timestamp=_ref("Time"), frame_id=_STR, id=_STR, lifetime=_ref("Time"), frame_locked=_BOOL,
        metadata=_arr(_ref("KeyValuePair")), arrows=_arr(_ref("ArrowPrimitive")), cubes=_arr(_ref("CubePrimitive")),
        spheres=_arr(_ref("SpherePrimitive")), cylinders=_arr(_ref("CylinderPrimitive")),
        lines=_arr(_ref("LinePrimitive")), triangles=_arr(_ref("TriangleListPrimitive")),
        texts=_arr(_ref("TextPrimitive")), models=_arr(_ref("ModelPrimitive")),
    ),
    # type: 0 MATCHING_ID, 1 ALL
    "SceneEntityDeletion": _obj(timestamp=_ref("Time"), type=_enum(0, 1), id=_STR),
}
_ROOTS: dict[str, dict] = {
    "foxglove.PoseInFrame": _obj(timestamp=_ref("Time"), frame_id=_STR, pose=_POSE),
    "foxglove.PosesInFrame": _obj(timestamp=_ref("Time"), frame_id=_STR, poses=_arr(_POSE)),
    "foxglove.SceneUpdate": _obj(deletions=_arr(_ref("SceneEntityDeletion")), entities=_arr(_ref("SceneEntity"))),
}


def json_schema(name: str) -> dict:
    """The JSON schema written for the Foxglove message ``name`` (e.g.
    ``foxglove.SceneUpdate``)."""
    return {"title": name, **_ROOTS[name], "$defs": _DEFS}


# ----------------------------------------------------------------------------
# Message pieces
# ----------------------------------------------------------------------------

_ROBOT = (0.12, 0.47, 0.71)
_PERSON = (0.55, 0.55, 0.55)
_GOAL = (0.17, 0.63, 0.17)
_PLAN = (1.0, 0.5, 0.05)


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> dict:
    return {
        "position": {"x": float(x), "y": float(y), "z": float(z)},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
    }


def _colour(rgb: tuple, a: float = 1.0) -> dict:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a}


def _cylinder(x: float, y: float, diameter: float, height: float, rgb: tuple, a: float = 1.0) -> dict:
    return {"pose": _pose(x, y, z=height / 2), "size": {"x": diameter, "y": diameter, "z": height},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": _colour(rgb, a)}


def _line(points: np.ndarray, rgb: tuple, thickness: float = 0.04, a: float = 1.0, z: float = 0.01) -> dict:
    return {"type": 0, "pose": _pose(0.0, 0.0), "thickness": thickness, "scale_invariant": False,
            "points": [{"x": float(x), "y": float(y), "z": z} for x, y in points],
            "color": _colour(rgb, a), "colors": [], "indices": []}


def _entity(ns: int, ident: str, **prims: list) -> dict:
    out = {"timestamp": _stamp(ns), "frame_id": FRAME, "id": ident, "lifetime": _stamp(0), "frame_locked": False,
           "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        out[kind] = prims.get(kind, [])
    return out


def _scene_update(ns: int, entities: list[dict]) -> dict:
    """Replace everything on the topic by ``entities`` (a delete-all first)."""
    return {"deletions": [{"timestamp": _stamp(ns), "type": 1, "id": ""}], "entities": entities}


def _headings(pos: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """Heading per state of tracks ``pos`` (S + 1, n, 2) along their last
    displacement; kept while standing still (``initial`` (n,) at the start)."""
    yaw = np.zeros(pos.shape[:2])
    cur = np.asarray(initial, float).copy()
    for k in range(pos.shape[0]):
        if k > 0:
            d = pos[k] - pos[k - 1]
            moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
            cur = np.where(moving, np.arctan2(d[:, 1], d[:, 0]), cur)
        yaw[k] = cur
    return yaw


def _path_yaws(points: np.ndarray) -> np.ndarray:
    """Heading along a path (T, 2) at each point (0 for a single point)."""
    if len(points) < 2:
        return np.zeros(len(points))
    d = np.gradient(np.asarray(points, float), axis=0)
    return np.arctan2(d[:, 1], d[:, 0])


def tube_edges(mean: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two edges of a 1-sigma tube around ``mean`` (T, 2): mean +- sigma
    along the path's unit normal (left, right)."""
    mean = np.asarray(mean, float)
    if len(mean) < 2:
        return mean.copy(), mean.copy()
    tangent = np.gradient(mean, axis=0)
    norm = np.hypot(tangent[:, 0], tangent[:, 1])
    tangent = tangent / np.where(norm > 1e-12, norm, 1.0)[:, None]
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    s = np.asarray(sigma, float)[:, None]
    return mean + s * normal, mean - s * normal


# ----------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------


def log_file_name(planner: str, index: int) -> str:
    return f"{planner}_{index}.mcap"


def _messages(r) -> list[tuple[str, int, dict]]:
    """(topic, log time ns, message) for every message of episode ``r``."""
    S, dt = r.steps, r.dt
    out: list[tuple[str, int, dict]] = []
    rp, hp, pr = r.robot_pos, r.humans_pos, r.humans_present
    g = r.goal
    d0 = g - rp[0]
    robot_yaw = _headings(rp[:, None, :], np.array([math.atan2(d0[1], d0[0])]))[:, 0]
    people_yaw = _headings(hp, np.zeros(hp.shape[1])) if hp.shape[1] else np.zeros((S + 1, 0))
    plans = {p.step: p for p in r.plans if p.step <= S}
    for k in range(S + 1):
        ns = _ns(k * dt)
        ts = _stamp(ns)
        out.append(("/robot", ns, {"timestamp": ts, "frame_id": FRAME, "pose": _pose(*rp[k], robot_yaw[k])}))
        idx = np.flatnonzero(pr[k])
        out.append(("/people", ns, {"timestamp": ts, "frame_id": FRAME,
                                    "poses": [_pose(*hp[k, i], people_yaw[k, i]) for i in idx]}))
        out.append(("/goal", ns, {"timestamp": ts, "frame_id": FRAME, "pose": _pose(*g)}))
        ents = [
            _entity(ns, "robot", cylinders=[_cylinder(*rp[k], 2 * r.robot_radius, 0.3, _ROBOT)]),
            _entity(ns, "goal", cylinders=[_cylinder(*g, 2 * r.goal_tolerance, 0.02, _GOAL, 0.6)]),
            _entity(ns, "robot/path", lines=[_line(rp[: k + 1], _ROBOT, 0.03)]),
        ]
        ents += [_entity(ns, f"person/{i}", cylinders=[_cylinder(*hp[k, i], 2 * float(r.human_radii[i]), 0.3,
                                                                  _PERSON)]) for i in idx]
        snap = plans.get(k)
        if snap is not None:
            mean = np.asarray(snap.mean, float)
            ents.append(_entity(ns, "plan/mean", lines=[_line(np.vstack([rp[k], mean]), _PLAN, 0.03, z=0.02)]))
            out.append(("/plan/mean", ns, {"timestamp": ts, "frame_id": FRAME,
                                           "poses": [_pose(x, y, a) for (x, y), a in zip(mean, _path_yaws(mean))]}))
            if snap.var is not None:
                sig = np.sqrt(np.clip(np.asarray(snap.var, float), 0.0, None))
                left, right = tube_edges(mean, sig)
                tube = _entity(
                    ns, "plan/tube",
                    cylinders=[_cylinder(x, y, 2 * s, 0.01, _PLAN, 0.25) for (x, y), s in zip(mean, sig)],
                    lines=[_line(left, _PLAN, 0.015, 0.8), _line(right, _PLAN, 0.015, 0.8)],
                )
                out.append(("/plan/tube", ns, _scene_update(ns, [tube])))
        out.append(("/scene", ns, _scene_update(ns, ents)))
    return out


def write_episode_log(r, path: Path | str) -> Path:
    """Write episode ``r`` (an ``EpisodeResult``) to the MCAP file ``path``
    (see the module docstring); returns the path."""
    from mcap.writer import Writer

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="sigp_torch")
        schema_ids = {
            name: w.register_schema(name=name, encoding="jsonschema", data=json.dumps(json_schema(name)).encode())
            for name in sorted(set(SCHEMA_NAMES.values()))
        }
        channels = {
            t: w.register_channel(topic=t, message_encoding="json", schema_id=schema_ids[name])
            for t, name in SCHEMA_NAMES.items()
        }
        seq = {t: 0 for t in TOPICS}
        for topic, ns, msg in _messages(r):
            w.add_message(channels[topic], log_time=ns, publish_time=ns, sequence=seq[topic],
                          data=json.dumps(msg, separators=(",", ":")).encode())
            seq[topic] += 1
        w.add_metadata("episode", {
            "planner": str(r.planner), "scenario": str(r.scenario), "index": str(r.index), "seed": str(r.seed),
            "status": str(r.status), "dt": repr(float(r.dt)), "steps": str(r.steps), "frame": FRAME,
        })
        w.finish()
    return path


def write_episode_logs(results: dict[str, list], out_dir: Path | str) -> dict[tuple[str, int], Path]:
    """One MCAP file per episode, ``out_dir/<planner>_<index>.mcap``; returns
    the paths by (planner, episode index)."""
    out = Path(out_dir)
    return {
        (p, r.index): write_episode_log(r, out / log_file_name(p, r.index))
        for p, rs in results.items()
        for r in rs
    }


def attach_log_paths(payload: Optional[dict], paths: dict[tuple[str, int], Path]) -> None:
    """Add ``log`` (the MCAP path) to each episode summary of a results JSON
    payload (:func:`~sigp_torch.sim.cli.results_json`), in place."""
    if not payload or not paths:
        return
    for p, entry in payload.get("planners", {}).items():
        for ep in entry.get("episodes", []):
            path = paths.get((p, ep.get("index")))
            if path is not None:
                ep["log"] = str(path)


# ----------------------------------------------------------------------------
# Reading
# ----------------------------------------------------------------------------


@dataclass
class EpisodeLog:
    """An episode log read back: ``messages[topic]`` is a list of (log time
    in seconds, decoded JSON message); ``channels[topic]`` is (schema name,
    schema encoding, message encoding); ``schemas[name]`` the JSON schema."""

    metadata: dict[str, str]
    channels: dict[str, tuple[str, str, str]] = field(default_factory=dict)
    schemas: dict[str, Any] = field(default_factory=dict)
    messages: dict[str, list[tuple[float, dict]]] = field(default_factory=dict)

    def times(self, topic: str) -> np.ndarray:
        return np.array([t for t, _ in self.messages.get(topic, [])])

    def positions(self, topic: str) -> list[np.ndarray]:
        """x, y per message: (2,) for a pose, (n, 2) for a list of poses."""
        out = []
        for _, m in self.messages.get(topic, []):
            if "pose" in m:
                p = m["pose"]["position"]
                out.append(np.array([p["x"], p["y"]]))
            else:
                out.append(np.array([[q["position"]["x"], q["position"]["y"]] for q in m["poses"]]).reshape(-1, 2))
        return out


def read_episode_log(path: Path | str) -> EpisodeLog:
    """Read an MCAP episode log written by :func:`write_episode_log`."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        log = EpisodeLog(metadata={})
        summary = reader.get_summary()
        if summary is not None:  # every channel, also those without messages
            for ch in summary.channels.values():
                sc = summary.schemas.get(ch.schema_id)
                log.channels[ch.topic] = (sc.name if sc else "", sc.encoding if sc else "", ch.message_encoding)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            name = schema.name if schema is not None else ""
            log.channels.setdefault(channel.topic, (name, schema.encoding if schema else "", channel.message_encoding))
            if schema is not None and name not in log.schemas and schema.encoding == "jsonschema":
                log.schemas[name] = json.loads(schema.data)
            log.messages.setdefault(channel.topic, []).append((message.log_time * 1e-9, json.loads(message.data)))
        for md in reader.iter_metadata():
            if md.name == "episode":
                log.metadata = dict(md.metadata)
    return log
