"""Robot recordings in: people tracks from ROS 2 bags and MCAP files.

:func:`read_recording` reads one topic of a rosbag2 recording (a directory with
``metadata.yaml``, sqlite3 or mcap storage), a bare ``.db3`` file or a plain MCAP
file of ROS 2 CDR messages (through ``rosbags``) and returns the same
:class:`~sigp_torch.data.recordings.Recording` the ``frame ped x y`` parser
returns (built with ``Recording.from_arrays``), so the window cutter, ``sigp
evaluate`` and the replay scenario take it unchanged.

Which fields hold the people is a :class:`TrackMapping` (built-in defaults per
message type in :data:`BUILTIN_MAPPINGS`, a YAML/JSON mapping file, command-line
flags; later ones win). Every message is one time: its ``header`` stamp, its
``log`` time in the bag, or its ``index`` times ``period``. Time 0 is the first
message with a person in it.

Resampling: the loaders expect one step of 10 frame ids per 0.4 s (the
planner's step, :data:`NOMINAL_DT`) and do not resample, so each person's
track is linearly interpolated at ``k * 0.4 s`` and written as frame
``10 * k``. Nothing is interpolated across a gap of more than ``max_gap``
seconds between two observations of a person (the loaders then see the gap).
A recording already at 0.4 s keeps its positions exactly.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..resample import interpolate_track
from .recordings import FRAME_STEP, NOMINAL_DT, Recording

__all__ = ["BUILTIN_MAPPINGS", "TrackMapping", "BagSource", "load_mapping", "resolve_mapping",
           "read_samples", "resample_tracks", "read_recording", "write_rows",
           "bag_source_from_args"]

#: ``id`` value meaning "the position in the array".
INDEX_ID = "@index"
TIME_SOURCES = ("header", "log", "index")

#: Defaults per message type. ``people_msgs`` / ``spencer_tracking_msgs`` are not in
#: rosbags' type stores: their definitions come from the bag or the mapping's ``definitions``.
BUILTIN_MAPPINGS: dict[str, dict[str, Any]] = {
    "visualization_msgs/msg/MarkerArray": {
        "array": "markers", "id": "id", "x": "pose.position.x", "y": "pose.position.y",
        "time": "log", "keep": {"action": [0]}},  # ADD/MODIFY; DELETE(ALL) markers are skipped
    "geometry_msgs/msg/PoseArray": {
        "array": "poses", "id": INDEX_ID, "x": "position.x", "y": "position.y", "time": "header"},
    "people_msgs/msg/People": {
        "array": "people", "id": "name", "x": "position.x", "y": "position.y", "time": "header"},
    "spencer_tracking_msgs/msg/TrackedPersons": {
        "array": "tracks", "id": "track_id", "x": "pose.pose.position.x", "y": "pose.pose.position.y",
        "time": "header"},
}


def _norm_type(name: str) -> str:
    parts = name.strip().split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name.strip()


@dataclasses.dataclass(frozen=True)
class TrackMapping:
    """Where the people are in a message.

    ``array``: field path of the list of people (``markers``); ``id``/``x``/``y``:
    field paths inside one element (``id: "@index"`` or null: the position in the
    array, which names a person only if the publisher keeps the order); ``time``:
    ``header`` (the ``stamp`` field: a ``builtin_interfaces/Time`` or seconds),
    ``log`` (the bag's log time) or ``index`` (message ``i`` at ``i * period`` s);
    ``max_gap``: seconds between two observations of a person beyond which the
    track is not interpolated; ``keep``: element field -> value (or list of
    values) an element must have to count; ``type``: the topic's message type
    (checked); ``topic``: default topic; ``definitions``: message type -> ``.msg``
    text (or a ``.msg`` file, relative to the mapping file) for types the bag
    does not define.
    """

    array: str
    x: str
    y: str
    id: str = INDEX_ID
    time: str = "log"
    stamp: str = "header.stamp"
    period: float = NOMINAL_DT
    max_gap: float = 1.5 * NOMINAL_DT
    keep: dict = dataclasses.field(default_factory=dict)
    type: Optional[str] = None
    topic: Optional[str] = None
    definitions: dict = dataclasses.field(default_factory=dict)


_KEYS = tuple(f.name for f in dataclasses.fields(TrackMapping))


def load_mapping(path) -> dict[str, Any]:
    """A mapping file (YAML, or JSON for ``.json``) as a dict; ``definitions``
    given as ``.msg`` files are read (relative to the file)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"mapping {path}: cannot read: {err.strerror or err}") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as err:  # noqa: BLE001 - yaml/json syntax errors become one line
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"mapping {path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'}: {first}") from None
    if not isinstance(data, dict):
        raise ValueError(f"mapping {path}: must hold a mapping of keys ({', '.join(_KEYS)})")
    defs = data.get("definitions")
    if isinstance(defs, dict):
        out = {}
        for name, value in defs.items():
            if isinstance(value, str) and value.strip().endswith(".msg") and "\n" not in value.strip():
                f = (path.parent / value.strip())
                try:
                    value = f.read_text(encoding="utf-8")
                except OSError as err:
                    raise ValueError(f"mapping {path}: definitions.{name}: cannot read {f}: "
                                     f"{err.strerror or err}") from None
            out[name] = value
        data = {**data, "definitions": out}
    return data


def _check_fields(data: dict, source: str) -> dict[str, Any]:
    bad = [k for k in data if k not in _KEYS]
    if bad:
        raise ValueError(f"{source}: unknown key {bad[0]!r} (valid: {', '.join(_KEYS)})")
    out = dict(data)
    for k in ("array", "x", "y", "stamp", "type", "topic"):
        if out.get(k) is not None and not isinstance(out[k], str):
            raise ValueError(f"{source}: '{k}' must be a string, got {out[k]!r}")
    if "id" in out and out["id"] is None:
        out["id"] = INDEX_ID
    if "id" in out and not isinstance(out["id"], str):
        raise ValueError(f"{source}: 'id' must be a field path or {INDEX_ID!r}, got {out['id']!r}")
    if "time" in out and out["time"] not in TIME_SOURCES:
        raise ValueError(f"{source}: 'time' must be one of {', '.join(TIME_SOURCES)}, got {out['time']!r}")
    for k in ("period", "max_gap"):
        if k in out:
            v = out[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{source}: '{k}' must be a positive number of seconds, got {v!r}")
            out[k] = float(v)
    for k in ("keep", "definitions"):
        if k in out and not isinstance(out[k], dict):
            raise ValueError(f"{source}: '{k}' must be a mapping, got {out[k]!r}")
    if out.get("type"):
        out["type"] = _norm_type(out["type"])
    return out


def resolve_mapping(msgtype: str, mapping: Optional[dict] = None, overrides: Optional[dict] = None, *,
                    topic: str = "?", source: str = "mapping") -> TrackMapping:
    """The mapping of a topic of ``msgtype``: built-in defaults, then ``mapping``
    (a dict, e.g. from :func:`load_mapping`), then ``overrides`` (None values ignored)."""
    msgtype = _norm_type(msgtype)
    given = _check_fields(dict(mapping or {}), source)
    flags = _check_fields({k: v for k, v in (overrides or {}).items() if v is not None}, "command line")
    for d in (given, flags):
        if d.get("type") and d["type"] != msgtype:
            raise ValueError(f"topic {topic!r} carries {msgtype}, but the {'mapping' if d is given else '--msg-type'} "
                             f"is for {d['type']}")
    merged = {**BUILTIN_MAPPINGS.get(msgtype, {}), **given, **flags, "type": msgtype}
    missing = [k for k in ("array", "x", "y") if not merged.get(k)]
    if missing:
        raise ValueError(
            f"topic {topic!r}: no built-in mapping for message type {msgtype} (built-in: "
            f"{', '.join(BUILTIN_MAPPINGS)}); give a --mapping file or --array/--id/--x/--y "
            f"(missing: {', '.join(missing)})")
    return TrackMapping(**merged)


# ------------------------------------------------------------------ reading


class _NoField(Exception):
    pass


def _get(obj: Any, path: str) -> Any:
    """``obj`` at a dotted field path (``pose.position.x``, ``markers[0].header``)."""
    cur = obj
    done = []
    for part in path.split("."):
        name, _, rest = part.partition("[")
        if name:
            fields = getattr(cur, "__dataclass_fields__", None)
            if fields is None or name not in fields or name.isupper():
                have = [f for f in (fields or {}) if not f.isupper() and not f.startswith("__")]
                where = ".".join(done) or getattr(cur, "__msgtype__", type(cur).__name__)
                raise _NoField(f"no field {path!r} ({where} has "
                               f"{'fields ' + ', '.join(have) if have else 'no fields: ' + type(cur).__name__})")
            cur = getattr(cur, name)
            done.append(name)
        while rest:
            idx, _, rest = rest.partition("]")
            rest = rest.lstrip("[")
            try:
                cur = cur[int(idx)]
            except (ValueError, IndexError, TypeError):
                raise _NoField(f"field {path!r}: no item [{idx}] in {'.'.join(done)}") from None
    return cur


def _stamp_ns(value: Any, path: str) -> int:
    for sec, nsec in (("sec", "nanosec"), ("secs", "nsecs")):
        if hasattr(value, sec) and hasattr(value, nsec):
            return int(getattr(value, sec)) * 1_000_000_000 + int(getattr(value, nsec))
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool) and math.isfinite(value):
        return int(round(float(value) * 1e9))  # seconds
    raise _NoField(f"field {path!r} is {type(value).__name__}, not a time stamp")


def _number(value: Any, path: str) -> float:
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return float(value)
    raise _NoField(f"field {path!r} is {getattr(value, '__msgtype__', type(value).__name__)}, not a number")


def _keep(el: Any, keep: dict) -> bool:
    for path, want in keep.items():
        values = want if isinstance(want, list) else [want]
        if _get(el, str(path)) not in values:
            return False
    return True


def _open(path: Path):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - rosbags is in the 'formats' extra
        raise ValueError("reading bags needs rosbags: pip install 'sigp-torch[formats]'") from None
    if not path.exists():
        raise ValueError(f"{path}: no such file or directory")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags raises several types; one line each
        raise ValueError(f"{path}: cannot read as a ROS 2 bag or MCAP file: {err}") from None
    return reader


def _register(reader, msgtype: str, m: TrackMapping, topic: str) -> None:
    """Make ``msgtype`` known to the reader's type store (mapping definitions, then rosbags' own)."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = reader.typestore
    if msgtype in store.fielddefs:
        return
    typs = {k: v for k, v in get_typestore(Stores.LATEST).fielddefs.items() if k not in store.fielddefs}
    for name, text in m.definitions.items():
        try:
            typs.update(get_types_from_msg(str(text), _norm_type(str(name))))
        except Exception as err:  # noqa: BLE001
            raise ValueError(f"mapping definitions.{name}: not a valid .msg definition: {err}") from None
    if msgtype not in typs:
        raise ValueError(f"topic {topic!r}: unknown message type {msgtype}: the bag does not define it; "
                         "add its .msg text under 'definitions' in the mapping")
    store.register({k: v for k, v in typs.items() if k not in store.fielddefs})


def read_samples(bag, topic: Optional[str] = None, mapping=None, **overrides):
    """The raw observations of the people on ``topic``.

    ``mapping``: a mapping file, a dict, a :class:`TrackMapping` or None;
    ``overrides``: mapping keys (None values ignored). Returns ``(times_ns (N,)
    int64 relative to the first observation, ids (N,) int64, xy (N, 2), mapping)``.
    Names as ids (``people_msgs``): integers if all are (``"12"``), else 0, 1, ...
    in order of first appearance.
    """
    path = Path(bag)
    if isinstance(mapping, TrackMapping):
        mapping = {k: v for k, v in dataclasses.asdict(mapping).items() if k != "type"}
    source = "mapping"
    if isinstance(mapping, (str, Path)):
        source = f"mapping {mapping}"
        mapping = load_mapping(mapping)
    topic = topic or (mapping or {}).get("topic")
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            have = ", ".join(sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)) or "none"
            what = f"no topic {topic!r}" if topic else "no --topic given"
            raise ValueError(f"{path}: {what} (topics: {have})")
        msgtype = conns[0].msgtype
        declared = overrides.get("type") or (mapping or {}).get("type")
        if msgtype == "__schemaless__" and declared:  # an MCAP channel without a schema: the mapping names it
            msgtype = _norm_type(str(declared))
        m = resolve_mapping(msgtype, mapping, overrides, topic=topic, source=source)
        _register(reader, msgtype, m, topic)
        times, ids, xy, where = [], [], [], []
        for i, (conn, log_ns, raw) in enumerate(reader.messages(connections=conns)):
            try:
                msg = reader.deserialize(raw, msgtype)
            except Exception as err:  # noqa: BLE001
                raise ValueError(f"topic {topic!r}, message {i}: cannot decode as {msgtype}: {err}") from None
            field = "?"
            try:
                field = m.array
                items = _get(msg, m.array)
                if not isinstance(items, (list, tuple)):
                    raise _NoField(f"field {m.array!r} is {type(items).__name__}, not an array")
                seen = set()
                rows = []
                for j, el in enumerate(items):
                    field = "keep"
                    if m.keep and not _keep(el, m.keep):
                        continue
                    field = m.id
                    pid = j if m.id == INDEX_ID else _get(el, m.id)
                    if isinstance(pid, float) and pid.is_integer():
                        pid = int(pid)
                    if not isinstance(pid, (int, np.integer)) or isinstance(pid, bool):
                        pid = str(pid)
                    if pid in seen:
                        raise ValueError(f"topic {topic!r}, message {i}: id {pid} occurs twice in {m.array}[] "
                                         f"(field {m.id!r}); restrict the elements with 'keep'")
                    seen.add(pid)
                    field = m.x
                    x = _number(_get(el, m.x), m.x)
                    field = m.y
                    y = _number(_get(el, m.y), m.y)
                    rows.append((pid, x, y))
                if not rows:
                    continue
                field = m.stamp
                t = (log_ns if m.time == "log" else _stamp_ns(_get(msg, m.stamp), m.stamp)
                     if m.time == "header" else int(round(i * m.period * 1e9)))
            except _NoField as err:
                raise ValueError(f"topic {topic!r} ({msgtype}), message {i}: {err}") from None
            except (AttributeError, TypeError) as err:
                raise ValueError(f"topic {topic!r} ({msgtype}), message {i}: field {field!r}: {err}") from None
            for pid, x, y in rows:
                times.append(t)
                ids.append(pid)
                xy.append((x, y))
                where.append(i)
    finally:
        reader.close()
    if not times:
        raise ValueError(f"topic {topic!r} ({msgtype}): no people in its messages (array {m.array!r} "
                         f"empty{' or filtered by keep' if m.keep else ''})")
    xy_a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    bad = np.flatnonzero(~np.isfinite(xy_a).all(axis=1))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"topic {topic!r}, message {where[k]}: position of id {ids[k]} is not finite: {xy_a[k]}")
    t_a = np.asarray(times, dtype=np.int64)
    return t_a - t_a.min(), _int_ids(ids), xy_a, m


def _int_ids(ids: list) -> np.ndarray:
    """Integer ids: ints as they are; names that are all integers (``"12"``) as
    those; other names 0, 1, ... in order of first appearance."""
    if all(not isinstance(p, str) for p in ids):
        return np.asarray(ids, dtype=np.int64)
    try:
        return np.asarray([int(str(p).strip()) for p in ids], dtype=np.int64)
    except ValueError:
        codes: dict[str, int] = {}
        return np.asarray([codes.setdefault(str(p), len(codes)) for p in ids], dtype=np.int64)


def resample_tracks(times_ns, ids, xy, *, dt: float = NOMINAL_DT, max_gap: float = 1.5 * NOMINAL_DT,
                    frame_step: int = FRAME_STEP, what: str = "recording"):
    """Tracks at ``k * dt`` seconds (``times_ns`` >= 0), linear in between, not
    across gaps over ``max_gap`` s. Returns ``(frames = frame_step * k, ids, xy)``
    sorted by (frame, id). A person seen twice at one time is a ``ValueError``."""
    times_ns = np.asarray(times_ns, dtype=np.int64)
    ids = np.asarray(ids, dtype=np.int64)
    xy = np.asarray(xy, dtype=np.float64)
    step = int(round(dt * 1e9))
    gap = int(round(max_gap * 1e9))
    order = np.lexsort((times_ns, ids))
    t, p, q = times_ns[order], ids[order], xy[order]
    dup = np.flatnonzero((p[1:] == p[:-1]) & (t[1:] == t[:-1]))
    if dup.size:
        k = int(dup[0])
        raise ValueError(f"{what}: person {p[k]} is observed twice at t = {t[k] / 1e9:.9g} s (equal time stamps: "
                         "with header stamps that are not set, use --time log)")
    # per person: the grid times within their track, by the rule TrackBuffer uses too
    cut = np.flatnonzero(p[1:] != p[:-1]) + 1
    out_k, out_p, out_xy = [], [], []
    for a, b in zip(np.r_[0, cut], np.r_[cut, len(t)]):
        k0 = -(-int(t[a]) // step)  # ceil
        k1 = int(t[b - 1]) // step
        if k1 < k0:
            continue
        ks = np.arange(k0, k1 + 1, dtype=np.int64)
        # ns as float64 are exact below 2**53; tol 0: an exact hit is a sample at the grid time
        vals, ok = interpolate_track(t[a:b], q[a:b], ks * step, max_gap=gap, tol=0.0)
        if not ok.any():
            continue
        out_k.append(ks[ok])
        out_p.append(np.full(int(ok.sum()), p[a]))
        out_xy.append(vals[ok])
    if not out_k:
        raise ValueError(f"{what}: no person is observed at any multiple of {dt:g} s (tracks too short)")
    ks, ps, pos = np.concatenate(out_k), np.concatenate(out_p), np.concatenate(out_xy)
    o = np.lexsort((ps, ks))
    return ks[o] * frame_step, ps[o], pos[o]


def read_recording(bag, topic: Optional[str] = None, mapping=None, **overrides) -> Recording:
    """One topic of a bag/MCAP file as a :class:`Recording` on the 0.4 s grid
    (frame ``10 * k`` at ``k * 0.4`` s). Arguments as in :func:`read_samples`."""
    t, ids, xy, m = read_samples(bag, topic, mapping, **overrides)
    frames, peds, pos = resample_tracks(t, ids, xy, max_gap=m.max_gap, what=f"{bag}, topic {topic or m.topic!r}")
    return Recording.from_arrays(frames, peds, pos, path=Path(bag))


def write_rows(rec: Recording, out) -> int:
    """Write ``rec`` as a ``frame ped x y`` file (tab separated, exact floats);
    ``out`` ``"-"``: stdout. Returns the number of rows."""
    lines = "".join(f"{int(f)}\t{int(p)}\t{float(x)!r}\t{float(y)!r}\n"
                    for f, p, (x, y) in zip(rec.frames, rec.ped_ids, rec.positions))
    if str(out) == "-":
        sys.stdout.write(lines)
    else:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(lines, encoding="utf-8")
    return rec.num_rows


# ---------------------------------------------------------------------- CLI


@dataclasses.dataclass(frozen=True)
class BagSource:
    """``--bag/--topic/--mapping`` and field flags of a command line."""

    bag: str
    topic: Optional[str] = None
    mapping: Optional[str] = None
    overrides: dict = dataclasses.field(default_factory=dict)

    def load(self) -> Recording:
        return read_recording(self.bag, self.topic, self.mapping, **self.overrides)


_FLAGS = (("msg_type", "type"), ("array", "array"), ("id", "id"), ("x", "x"), ("y", "y"), ("time", "time"),
          ("stamp", "stamp"), ("period", "period"), ("max_gap", "max_gap"))


def bag_source_from_args(args) -> Optional[BagSource]:
    """The :class:`BagSource` of parsed arguments, or None without ``--bag``."""
    flags = {key: getattr(args, name, None) for name, key in _FLAGS}
    if getattr(args, "bag", None) is None:
        used = [n for n in ("topic", "mapping") if getattr(args, n, None) is not None]
        used += [name for name, key in _FLAGS if flags[key] is not None]
        if used:
            raise ValueError(f"--{used[0].replace('_', '-')} needs --bag FILE")
        return None
    return BagSource(args.bag, args.topic, args.mapping, {k: v for k, v in flags.items() if v is not None})
