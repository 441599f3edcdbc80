"""Robot recordings in (issue 13, part 4): people tracks from ROS 2 bags / MCAP files.

The bags are written here from the first 200 frames of the vendored
``crowds_zara02.txt`` (one message per frame, frame ``10 k`` at ``k * 0.4`` s,
the people of a message in a shuffled order); the expected rows/windows/metrics
are those of the same rows as a ``frame ped x y`` file read by the existing
parser (frames rebased to start at 0, as the bag reader counts from the first
message with a person).
"""
import json
import types

import numpy as np
import pytest
import torch

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")

from rosbags.interfaces import Nodetype  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from sigp_torch.cli import main  # noqa: E402
from sigp_torch.data import focal_windows, load_recording  # noqa: E402
from sigp_torch.data.bags import BagSource, read_recording, resample_tracks  # noqa: E402
from sigp_torch.data.splits import RAW_DIR  # noqa: E402
from sigp_torch.evaluate import load_windows  # noqa: E402

BASE_NS = 1_700_000_000 * 10**9 + 123_456_789
STEP_NS = 400_000_000
STEM = "crowds_zara02"

PERSON_MSG = """string name
geometry_msgs/Point position
geometry_msgs/Point velocity
float64 reliability
string[] tagnames
string[] tags
"""
PEOPLE_MSG = "std_msgs/Header header\npeople_msgs/Person[] people\n"
CROWD_MSG = "builtin_interfaces/Time stamp\ncrowd_msgs/Agent[] agents\n"
AGENT_MSG = "uint32 track\nfloat64 px\nfloat64 py\n"


# ------------------------------------------------------------------ helpers


def _field_default(ts, node, detail):
    if node == Nodetype.BASE:
        typ = detail[0]
        return "" if typ == "string" else False if typ == "bool" else 0.0 if typ.startswith("float") else 0
    if node == Nodetype.NAME:
        return _msg(ts, detail)
    inner, size = detail
    if inner[0] == Nodetype.BASE and inner[1][0] != "string":
        dtype = np.uint8 if inner[1][0] in ("byte", "char", "octet") else np.dtype(inner[1][0])
        return np.zeros(size if node == Nodetype.ARRAY else 0, dtype=dtype)
    return [_field_default(ts, *inner) for _ in range(size if node == Nodetype.ARRAY else 0)]


def _msg(ts, msgtype, **values):
    """A rosbags message of ``msgtype`` with defaults for the fields not in ``values``."""
    _, fields = ts.fielddefs[msgtype]
    kw = {name: values[name] if name in values else _field_default(ts, *desc) for name, desc in fields}
    return ts.types[msgtype](**kw)


def _time(ts, ns):
    return _msg(ts, "builtin_interfaces/msg/Time", sec=ns // 10**9, nanosec=ns % 10**9)


def _frames(truth):
    """Per message: (k, time ns, [(ped, x, y)] in a shuffled order)."""
    rng = np.random.default_rng(7)
    out = []
    for f in np.unique(truth.frames):
        sel = np.flatnonzero(truth.frames == f)
        rows = [(int(truth.ped_ids[i]), float(truth.positions[i, 0]), float(truth.positions[i, 1])) for i in sel]
        rows = [rows[j] for j in rng.permutation(len(rows))]
        out.append((int(f) // 10, BASE_NS + int(f) // 10 * STEP_NS, rows))
    return out


def _jitter(k):
    return int((k * 7919) % 37) * 1_000_000  # 0..36 ms, not on the 0.4 s grid


def _markers(ts, t_ns, rows):
    pose = lambda x, y: _msg(ts, "geometry_msgs/msg/Pose",  # noqa: E731
                             position=_msg(ts, "geometry_msgs/msg/Point", x=x, y=y, z=0.0))
    head = _msg(ts, "std_msgs/msg/Header", stamp=_time(ts, t_ns), frame_id="map")
    markers = [_msg(ts, "visualization_msgs/msg/Marker", header=head, id=0, action=3)]  # DELETEALL: skipped
    markers += [_msg(ts, "visualization_msgs/msg/Marker", header=head, ns="people", id=p, action=0, pose=pose(x, y))
                for p, x, y in rows]
    return _msg(ts, "visualization_msgs/msg/MarkerArray", markers=markers)


def _people_store():
    ts = get_typestore(Stores.LATEST)
    typs = get_types_from_msg(PERSON_MSG, "people_msgs/msg/Person")
    typs.update(get_types_from_msg(PEOPLE_MSG, "people_msgs/msg/People"))
    typs.update(get_types_from_msg(AGENT_MSG, "crowd_msgs/msg/Agent"))
    typs.update(get_types_from_msg(CROWD_MSG, "crowd_msgs/msg/Crowd"))
    ts.register(typs)
    return ts


def write_rosbag2_markers(path, truth, storage):
    """rosbag2 (sqlite3 or mcap storage), MarkerArray on /people/markers (log time = frame time)
    and a std_msgs/String topic /chatter."""
    ts = get_typestore(Stores.LATEST)
    with Writer(path, version=9, storage_plugin=storage) as w:
        conn = w.add_connection("/people/markers", "visualization_msgs/msg/MarkerArray", typestore=ts)
        chat = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        for k, t_ns, rows in _frames(truth):
            w.write(conn, t_ns, ts.serialize_cdr(_markers(ts, t_ns, rows), "visualization_msgs/msg/MarkerArray"))
        w.write(chat, BASE_NS, ts.serialize_cdr(_msg(ts, "std_msgs/msg/String", data="hi"), "std_msgs/msg/String"))


def write_rosbag2_people(path, truth):
    """rosbag2 mcap storage, people_msgs/People (defined in the bag) on /people; names = ped ids;
    header stamps on the frame grid, log times jittered off it."""
    ts = _people_store()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/people", "people_msgs/msg/People", typestore=ts)
        for k, t_ns, rows in _frames(truth):
            people = [_msg(ts, "people_msgs/msg/Person", name=str(p), reliability=1.0,
                           position=_msg(ts, "geometry_msgs/msg/Point", x=x, y=y, z=0.0)) for p, x, y in rows]
            head = _msg(ts, "std_msgs/msg/Header", stamp=_time(ts, t_ns), frame_id="map")
            msg = _msg(ts, "people_msgs/msg/People", header=head, people=people)
            w.write(conn, t_ns + _jitter(k), ts.serialize_cdr(msg, "people_msgs/msg/People"))


def write_plain_mcap_markers(path, truth):
    """Plain MCAP (mcap_ros2 writer, dict messages): MarkerArray on /tracks, log time jittered."""
    from mcap_ros2.writer import Writer as McapWriter

    ts = get_typestore(Stores.LATEST)
    msgdef, _ = ts.generate_msgdef("visualization_msgs/msg/MarkerArray", ros_version=2)
    with open(path, "wb") as fh:
        w = McapWriter(fh)
        schema = w.register_msgdef("visualization_msgs/msg/MarkerArray", msgdef)
        for k, t_ns, rows in _frames(truth):
            stamp = {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}
            markers = [{"header": {"stamp": stamp, "frame_id": "map"}, "ns": "people", "id": p, "action": 0,
                        "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": {"w": 1.0}}}
                       for p, x, y in rows]
            w.write_message("/tracks", schema, {"markers": markers}, log_time=t_ns + _jitter(k))
        w.finish()


def write_plain_mcap_custom(path, truth, schemaless=False):
    """Plain MCAP, custom crowd_msgs/Crowd without a definition in the file (schema encoding '';
    ``schemaless``: a channel without a schema, the type known only from the mapping)."""
    from mcap.writer import Writer as RawWriter

    ts = _people_store()
    with open(path, "wb") as fh:
        w = RawWriter(fh)
        w.start(profile="ros2")
        sid = 0 if schemaless else w.register_schema("crowd_msgs/msg/Crowd", "", b"")
        cid = w.register_channel("/crowd", "cdr", sid)
        for k, t_ns, rows in _frames(truth):
            agents = [_msg(ts, "crowd_msgs/msg/Agent", track=p, px=x, py=y) for p, x, y in rows]
            msg = _msg(ts, "crowd_msgs/msg/Crowd", stamp=_time(ts, t_ns), agents=agents)
            w.add_message(cid, t_ns + _jitter(k), ts.serialize_cdr(msg, "crowd_msgs/msg/Crowd"), t_ns)
        w.finish()


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """The equivalent text file and the four recordings of it."""
    rec = load_recording(RAW_DIR / "all_data" / f"{STEM}.txt")
    keep = np.unique(rec.frames)[:200]
    sel = np.isin(rec.frames, keep)
    f0 = int(keep[0])
    txt_dir = tmp_path_factory.mktemp("txt")
    with open(txt_dir / f"{STEM}.txt", "w", encoding="utf-8") as fh:
        for f, p, (x, y) in zip(rec.frames[sel], rec.ped_ids[sel], rec.positions[sel]):
            fh.write(f"{int(f) - f0} {int(p)} {float(x)!r} {float(y)!r}\n")
    truth = load_recording(txt_dir / f"{STEM}.txt")
    root = tmp_path_factory.mktemp("bags")
    (root / "sq").mkdir()
    (root / "mc").mkdir()
    (root / "cu").mkdir()
    write_rosbag2_markers(root / "sq" / STEM, truth, StoragePlugin.SQLITE3)
    write_rosbag2_people(root / "mc" / STEM, truth)
    write_plain_mcap_markers(root / f"{STEM}.mcap", truth)
    write_plain_mcap_custom(root / "cu" / f"{STEM}.mcap", truth)
    (root / "agent.msg").write_text(AGENT_MSG, encoding="utf-8")
    mapping = root / "crowd.yaml"
    mapping.write_text(
        "type: crowd_msgs/msg/Crowd\ntopic: /crowd\narray: agents\nid: track\nx: px\ny: py\n"
        "time: header\nstamp: stamp\ndefinitions:\n  crowd_msgs/msg/Agent: agent.msg\n"
        "  crowd_msgs/msg/Crowd: |\n    builtin_interfaces/Time stamp\n    crowd_msgs/Agent[] agents\n",
        encoding="utf-8")
    sources = {
        "rosbag2-sqlite3-markers": (root / "sq" / STEM, ["--topic", "/people/markers"]),
        "rosbag2-mcap-people": (root / "mc" / STEM, ["--topic", "/people"]),
        "plain-mcap-markers": (root / f"{STEM}.mcap",
                               ["--topic", "/tracks", "--time", "header", "--stamp", "markers[0].header.stamp"]),
        "plain-mcap-custom": (root / "cu" / f"{STEM}.mcap", ["--mapping", str(mapping)]),
    }
    return types.SimpleNamespace(truth=truth, txt_dir=txt_dir, f0=f0, root=root, mapping=mapping, sources=sources)


def _source(data, name) -> BagSource:
    """The BagSource the command-line flags of ``name`` give (parsed by the real parser)."""
    from sigp_torch.cli import build_parser
    from sigp_torch.data.bags import bag_source_from_args

    path, flags = data.sources[name]
    args = build_parser().parse_args(["convert", "--bag", str(path), "--out", "-", *flags])
    return bag_source_from_args(args)


def _cli(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


SOURCES = ["rosbag2-sqlite3-markers", "rosbag2-mcap-people", "plain-mcap-markers", "plain-mcap-custom"]


# ------------------------------------------------------------------- rows


@pytest.mark.parametrize("name", SOURCES)
def test_bag_rows_equal_text_rows(data, name):
    rec = _source(data, name).load()
    assert rec.num_rows == data.truth.num_rows > 1000
    np.testing.assert_array_equal(rec.frames, data.truth.frames)
    np.testing.assert_array_equal(rec.ped_ids, data.truth.ped_ids)
    np.testing.assert_array_equal(rec.positions, data.truth.positions)  # exact: on the grid, no interpolation
    assert rec.scene == data.truth.scene == "zara2"


@pytest.mark.parametrize("name", SOURCES)
def test_evaluate_windows_equal(data, name):
    want = load_windows(str(data.txt_dir), None, 8, 12, 12)
    got = load_windows(None, None, 8, 12, 12, bag=_source(data, name))
    assert len(got) == len(want) > 100
    for a, b in zip(got, want):
        for key in ("positions", "mask", "ped_ids", "complete", "frames"):
            assert torch.equal(getattr(a, key), getattr(b, key)), key
        assert (a.scene, a.recording, a.start_frame, a.dt, a.kind) == (b.scene, b.recording, b.start_frame, b.dt,
                                                                         b.kind)


_EVAL = ["evaluate", "--json", "--no-progress", "--no-baselines", "--stride", "4", "--threads", "1"]


@pytest.mark.parametrize("name", ["rosbag2-sqlite3-markers", "plain-mcap-custom"])
def test_evaluate_cli_bag_equals_data(data, name, capsys):
    code, out, _ = _cli(capsys, [*_EVAL, "--data", data.txt_dir])
    assert code == 0
    want = json.loads(out)["results"]
    path, flags = data.sources[name]
    code, out, _ = _cli(capsys, [*_EVAL, "--bag", path, *flags])
    assert code == 0
    got = json.loads(out)["results"]
    assert got == want
    assert got["sIGP learned"]["zara2"]["windows"] > 100


def _simulate(capsys, seed, *source):
    argv = ["simulate", "--scenario", "replay", "--planner", "straight", "--episodes", "3", "--max-steps", "4",
            "--no-progress", "--seed", seed, "--json", "-", *source]
    code, out, err = _cli(capsys, argv)
    assert code == 0, err
    return _untimed(json.loads(out))


def _untimed(x):
    """Results without the wall-clock timings (``plan_time_*``, ``elapsed_s``)."""
    if isinstance(x, dict):
        return {k: _untimed(v) for k, v in x.items() if not (k.startswith("plan_time") or k == "elapsed_s")}
    if isinstance(x, list):
        return [_untimed(v) for v in x]
    return x


@pytest.mark.parametrize("seed", [0, 11])
@pytest.mark.parametrize("name", ["rosbag2-mcap-people", "plain-mcap-markers"])
def test_simulate_replay_bag_equals_data(data, name, seed, capsys):
    want = _simulate(capsys, seed, "--data", data.txt_dir)
    path, flags = data.sources[name]
    got = _simulate(capsys, seed, "--bag", path, *flags)
    assert got["planners"] == want["planners"]
    assert got["human"] == want["human"]
    files = {e["info"]["file"] for e in got["planners"]["straight"]["episodes"]}
    assert files == {STEM}
    for d in (got, want):
        d["scenario"].pop("data_dir"), d["scenario"].pop("frame_dt_overrides")
    assert got["scenario"] == want["scenario"]


def test_replay_layouts_equal(data):
    """The episodes' tracks (robot start/goal, everybody's times and positions) for a few seeds."""
    from sigp_torch.cli import build_parser
    from sigp_torch.sim.cli import _parse_kv
    from sigp_torch.sim.cli import run_with_bag
    from sigp_torch.sim.scenarios import load_scenario

    def layouts(ns):
        scn = load_scenario(ns.scenario, {**_parse_kv(ns.set, "--set"), "data_dir": ns.data_dir})
        return [scn.sample(np.random.default_rng(s)) for s in (0, 1, 2, 3)]

    path, flags = data.sources["rosbag2-sqlite3-markers"]
    args = build_parser().parse_args(["simulate", "--scenario", "replay", "--bag", str(path), *flags])
    got = run_with_bag(args, layouts)
    want = layouts(types.SimpleNamespace(scenario="replay", set=None, data_dir=str(data.txt_dir)))
    assert len({lay.info["ego_ped_id"] for lay in want}) > 1
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a.robot_start, b.robot_start)
        np.testing.assert_array_equal(a.robot_goal, b.robot_goal)
        assert a.time_limit == b.time_limit and a.info == b.info
        assert len(a.tracks) == len(b.tracks) > 0
        for (ta, xa), (tb, xb) in zip(a.tracks, b.tracks):
            np.testing.assert_array_equal(ta, tb)
            np.testing.assert_array_equal(xa, xb)


@pytest.mark.parametrize("name", ["rosbag2-sqlite3-markers", "plain-mcap-custom"])
def test_convert_round_trip(data, name, tmp_path, capsys):
    path, flags = data.sources[name]
    out = tmp_path / "tracks.txt"
    code, _, err = _cli(capsys, ["convert", "--bag", path, *flags, "--out", out])
    assert code == 0, err
    assert f"{data.truth.num_rows} rows" in err
    rec = load_recording(out)  # the existing parser
    np.testing.assert_array_equal(rec.frames, data.truth.frames)
    np.testing.assert_array_equal(rec.ped_ids, data.truth.ped_ids)
    np.testing.assert_array_equal(rec.positions, data.truth.positions)


def test_schemaless_channel_typed_by_the_mapping(data, tmp_path):
    path = tmp_path / f"{STEM}.mcap"
    write_plain_mcap_custom(path, data.truth, schemaless=True)
    rec = read_recording(path, mapping=data.mapping)
    np.testing.assert_array_equal(rec.frames, data.truth.frames)
    np.testing.assert_array_equal(rec.ped_ids, data.truth.ped_ids)
    np.testing.assert_array_equal(rec.positions, data.truth.positions)


# ------------------------------------------------------------- resampling


def test_resample_interpolates_on_the_grid_and_keeps_gaps():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 3.05, 0.1) + rng.uniform(-0.02, 0.02, 31)
    t[0] = 0.0
    t = np.concatenate([t[t <= 1.25], t[t >= 2.35]])  # a 1.1 s hole
    ns = np.round(t * 1e9).astype(np.int64)
    xy = np.stack([1.0 + 0.5 * t, -2.0 + 0.25 * t], axis=1)  # straight line: interpolation is exact
    frames, ids, pos = resample_tracks(ns, np.full(t.shape, 4), xy)
    k_last = int(np.floor(t[-1] / 0.4 + 1e-12))
    want_k = [k for k in range(k_last + 1) if (0.4 * k <= t[t <= 1.25].max()) or (0.4 * k >= t[t >= 2.35].min())]
    np.testing.assert_array_equal(frames, 10 * np.array(want_k))
    np.testing.assert_array_equal(ids, 4)
    tk = 0.4 * np.array(want_k)
    np.testing.assert_allclose(pos, np.stack([1.0 + 0.5 * tk, -2.0 + 0.25 * tk], axis=1), atol=1e-12)
    frames, _, _ = resample_tracks(ns, np.full(t.shape, 4), xy, max_gap=2.0)  # bridged
    np.testing.assert_array_equal(frames, 10 * np.arange(k_last + 1))
    # the gap survives into the windows: a 3-step window over it is rejected as a gap
    rec_frames, rec_ids, rec_pos = resample_tracks(ns, np.full(t.shape, 4), xy)
    from sigp_torch.data import Recording

    ds = focal_windows(Recording.from_arrays(rec_frames, rec_ids, rec_pos), 2, 1)
    assert ds.summary.rejected["gap_in_track"] > 0
    with pytest.raises(ValueError, match="person 4 is observed twice"):
        resample_tracks(np.array([0, 5, 5]), np.array([4, 4, 4]), np.zeros((3, 2)))


def test_posearray_ids_are_array_positions_and_index_time(tmp_path):
    ts = get_typestore(Stores.LATEST)
    path = tmp_path / "poses"
    pts = [[(0.0, 0.0), (5.0, 1.0)], [(0.1, 0.0), (5.0, 1.1)], [(0.2, 0.0), (5.0, 1.2)]]
    with Writer(path, version=9) as w:
        conn = w.add_connection("/poses", "geometry_msgs/msg/PoseArray", typestore=ts)
        for i, row in enumerate(pts):
            poses = [_msg(ts, "geometry_msgs/msg/Pose", position=_msg(ts, "geometry_msgs/msg/Point", x=x, y=y, z=0.0))
                     for x, y in row]
            head = _msg(ts, "std_msgs/msg/Header", stamp=_time(ts, 5 * 10**9 + i * STEP_NS))
            w.write(conn, 99 + i, ts.serialize_cdr(_msg(ts, "geometry_msgs/msg/PoseArray", header=head, poses=poses),
                                                 "geometry_msgs/msg/PoseArray"))
    rec = read_recording(path, "/poses")  # built-in: header stamps, id = array position
    np.testing.assert_array_equal(rec.frames, [0, 0, 10, 10, 20, 20])
    np.testing.assert_array_equal(rec.ped_ids, [0, 1, 0, 1, 0, 1])
    np.testing.assert_array_equal(rec.positions, np.array(pts).reshape(-1, 2))
    rec = read_recording(path, "/poses", time="index", period=0.2)  # messages 0.2 s apart: every other one
    np.testing.assert_array_equal(rec.frames, [0, 0, 10, 10])
    np.testing.assert_array_equal(rec.positions, np.array([pts[0], pts[2]]).reshape(-1, 2))


# ----------------------------------------------------------------- errors


def _one_line_error(code, err, *parts):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for p in parts:
        assert p in lines[0], (p, lines[0])


def test_missing_topic_and_unknown_type_and_missing_field(data, capsys):
    path, _ = data.sources["rosbag2-sqlite3-markers"]
    code, _, err = _cli(capsys, ["evaluate", "--bag", path, "--topic", "/nope", "--no-progress"])
    _one_line_error(code, err, "'/nope'", "/people/markers")
    code, _, err = _cli(capsys, ["convert", "--bag", path, "--topic", "/chatter", "--out", "-"])
    _one_line_error(code, err, "'/chatter'", "std_msgs/msg/String", "--mapping")
    code, _, err = _cli(capsys, ["convert", "--bag", path, "--topic", "/people/markers", "--x", "pose.position.q",
                                 "--out", "-"])
    _one_line_error(code, err, "'/people/markers'", "'pose.position.q'", "x, y, z")
    code, _, err = _cli(capsys, ["simulate", "--scenario", "replay", "--bag", path, "--topic", "/people/markers",
                                 "--y", "pose.orientation", "--no-progress"])
    _one_line_error(code, err, "'/people/markers'", "'pose.orientation'", "not a number")
    custom, _ = data.sources["plain-mcap-custom"]
    code, _, err = _cli(capsys, ["convert", "--bag", custom, "--topic", "/crowd", "--array", "agents", "--id",
                                 "track", "--x", "px", "--y", "py", "--out", "-"])
    _one_line_error(code, err, "'/crowd'", "unknown message type crowd_msgs/msg/Crowd", "definitions")


def test_bad_mapping_and_flags(data, tmp_path, capsys):
    path, _ = data.sources["rosbag2-sqlite3-markers"]
    bad_key = tmp_path / "bad.yaml"
    bad_key.write_text("array: markers\nx_field: pose.position.x\n", encoding="utf-8")
    code, _, err = _cli(capsys, ["simulate", "--scenario", "replay", "--bag", path, "--topic", "/people/markers",
                                 "--mapping", bad_key, "--no-progress"])
    _one_line_error(code, err, "'x_field'", str(bad_key))
    broken = tmp_path / "broken.json"
    broken.write_text("{\"array\": ", encoding="utf-8")
    code, _, err = _cli(capsys, ["evaluate", "--bag", path, "--topic", "/people/markers", "--mapping", broken,
                                 "--no-progress"])
    _one_line_error(code, err, str(broken), "JSON")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"type": "geometry_msgs/PoseArray"}), encoding="utf-8")
    code, _, err = _cli(capsys, ["convert", "--bag", path, "--topic", "/people/markers", "--mapping", wrong,
                                 "--out", "-"])
    _one_line_error(code, err, "visualization_msgs/msg/MarkerArray", "geometry_msgs/msg/PoseArray")
    code, _, err = _cli(capsys, ["evaluate", "--data", data.txt_dir, "--topic", "/people/markers", "--no-progress"])
    _one_line_error(code, err, "--topic needs --bag")
    code, _, err = _cli(capsys, ["simulate", "--bag", path, "--topic", "/people/markers", "--no-progress"])
    _one_line_error(code, err, "replays no recordings")
    code, _, err = _cli(capsys, ["convert", "--bag", tmp_path / "missing.mcap", "--topic", "/x", "--out", "-"])
    _one_line_error(code, err, "missing.mcap")
