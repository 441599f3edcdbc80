"""``sigp simulate --log DIR``: MCAP episode logs in Foxglove's schemas."""

import json
import math

import numpy as np
import pytest

from sigp_torch.sim import cli
from sigp_torch.sim.episode_log import json_schema, read_episode_log, tube_edges

pytest.importorskip("mcap")

STEPS, SEED = 15, 4
EXPECTED = {
    "/robot": "foxglove.PoseInFrame",
    "/people": "foxglove.PosesInFrame",
    "/goal": "foxglove.PoseInFrame",
    "/plan/mean": "foxglove.PosesInFrame",
    "/plan/tube": "foxglove.SceneUpdate",
    "/scene": "foxglove.SceneUpdate",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One CLI run (sigp and straight, one short episode) and the same
    episodes re-run through run_benchmark."""
    from sigp_torch.sim.harness import run_benchmark
    from sigp_torch.sim.scenarios import load_scenario

    tmp = tmp_path_factory.mktemp("log")
    rc = cli.main(["simulate", "--planner", "sigp,straight", "--episodes", "1", "--max-steps", str(STEPS),
                   "--seed", str(SEED), "--log", str(tmp / "logs"), "--json", str(tmp / "results.json"),
                   "--no-progress"])
    assert rc == 0
    results = run_benchmark(load_scenario("circle_crossing", {}), ["sigp", "straight"], 1, SEED,
                            max_steps=STEPS)
    return tmp, json.loads((tmp / "results.json").read_text()), results


def _raw(path):
    """(schema, channel, message, decoded JSON) straight from the mcap reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [(s, c, m, json.loads(m.data)) for s, c, m in make_reader(f).iter_messages(log_time_order=True)]


def _by_topic(raw):
    out = {}
    for s, c, m, d in raw:
        out.setdefault(c.topic, []).append((m.log_time, d))
    return out


def _xy(pose):
    return [pose["position"]["x"], pose["position"]["y"]]


def test_results_json_names_one_log_per_episode(run):
    tmp, data, _ = run
    for p in ("sigp", "straight"):
        (ep,) = data["planners"][p]["episodes"]
        assert ep["log"] == str(tmp / "logs" / f"{p}_0.mcap")
    assert sorted(x.name for x in (tmp / "logs").iterdir()) == ["sigp_0.mcap", "straight_0.mcap"]


def test_positions_per_state_equal_the_episode(run):
    tmp, data, results = run
    r = results["sigp"][0]
    assert r.steps == STEPS and len(r.plans) == STEPS  # a short timeout episode with a plan every step
    assert data["planners"]["sigp"]["episodes"][0]["status"] == r.status
    topics = _by_topic(_raw(tmp / "logs" / "sigp_0.mcap"))
    assert set(topics) == set(EXPECTED)
    states = [round(k * r.dt * 1e9) for k in range(r.steps + 1)]
    for t in ("/robot", "/people", "/goal", "/scene"):
        assert [ns for ns, _ in topics[t]] == states, t
    for t in ("/plan/mean", "/plan/tube"):
        assert [ns for ns, _ in topics[t]] == [round(p.time * 1e9) for p in r.plans], t
    for k, (_, m) in enumerate(topics["/robot"]):
        np.testing.assert_allclose(_xy(m["pose"]), r.robot_pos[k], atol=1e-12)
        assert m["frame_id"] == "world"
        assert m["timestamp"]["sec"] + m["timestamp"]["nsec"] * 1e-9 == pytest.approx(k * r.dt)
    for k, (_, m) in enumerate(topics["/people"]):
        want = r.humans_pos[k][r.humans_present[k]]
        np.testing.assert_allclose(np.array([_xy(q) for q in m["poses"]]).reshape(-1, 2), want, atol=1e-12)
    for _, m in topics["/goal"]:
        np.testing.assert_allclose(_xy(m["pose"]), r.goal)
    for snap, (_, m) in zip(r.plans, topics["/plan/mean"]):
        np.testing.assert_allclose([_xy(q) for q in m["poses"]], snap.mean, atol=1e-12)
    for snap, (_, m) in zip(r.plans, topics["/plan/tube"]):
        (ent,) = m["entities"]
        np.testing.assert_allclose([_xy(c["pose"]) for c in ent["cylinders"]], snap.mean, atol=1e-12)
        np.testing.assert_allclose([c["size"]["x"] / 2 for c in ent["cylinders"]], np.sqrt(snap.var), rtol=1e-12)
    for k, (_, m) in enumerate(topics["/scene"]):
        ents = {e["id"]: e for e in m["entities"]}
        np.testing.assert_allclose(_xy(ents["robot"]["cylinders"][0]["pose"]), r.robot_pos[k], atol=1e-12)
        assert len(ents["robot/path"]["lines"][0]["points"]) == k + 1
        for i in range(r.humans_pos.shape[1]):
            if r.humans_present[k, i]:
                cyl = ents[f"person/{i}"]["cylinders"][0]
                np.testing.assert_allclose(_xy(cyl["pose"]), r.humans_pos[k, i], atol=1e-12)
                assert cyl["size"]["x"] == pytest.approx(2 * r.human_radii[i])
            else:
                assert f"person/{i}" not in ents
        assert ("plan/mean" in ents) == (k < r.steps)


def test_a_planner_without_plans_logs_no_plan_messages(run):
    tmp, _, results = run
    r = results["straight"][0]
    topics = _by_topic(_raw(tmp / "logs" / "straight_0.mcap"))
    assert "/plan/mean" not in topics and "/plan/tube" not in topics
    assert len(topics["/robot"]) == r.steps + 1
    np.testing.assert_allclose([_xy(m["pose"]) for _, m in topics["/robot"]], r.robot_pos, atol=1e-12)
    log = read_episode_log(tmp / "logs" / "straight_0.mcap")
    assert log.channels["/plan/mean"] == ("foxglove.PosesInFrame", "jsonschema", "json")  # declared, empty


def test_reader_helper_and_metadata(run):
    tmp, _, results = run
    r = results["sigp"][0]
    log = read_episode_log(tmp / "logs" / "sigp_0.mcap")
    assert log.metadata["planner"] == "sigp" and int(log.metadata["steps"]) == r.steps
    assert int(log.metadata["seed"]) == r.seed and float(log.metadata["dt"]) == r.dt
    np.testing.assert_allclose(log.times("/robot"), np.arange(r.steps + 1) * r.dt, atol=1e-9)
    np.testing.assert_allclose(np.stack(log.positions("/robot")), r.robot_pos, atol=1e-12)
    for k, xy in enumerate(log.positions("/people")):
        np.testing.assert_allclose(xy, r.humans_pos[k][r.humans_present[k]], atol=1e-12)


# ----------------------------------------------------------------------------
# Schemas
# ----------------------------------------------------------------------------


def _validate(value, schema, defs, where="$"):
    """A small JSON Schema check (type, properties, required, items, $ref,
    enum, minimum, maximum); raises AssertionError at the first mismatch."""
    if "$ref" in schema:
        return _validate(value, defs[schema["$ref"].split("/")[-1]], defs, where)
    kinds = {"object": dict, "array": list, "string": str, "boolean": bool}
    t = schema.get("type")
    if t in ("number", "integer"):
        assert isinstance(value, (int, float)) and not isinstance(value, bool), where
        assert t == "number" or float(value).is_integer(), where
        assert math.isfinite(value), where
    elif t is not None:
        assert isinstance(value, kinds[t]), f"{where}: {type(value).__name__} is not {t}"
    if "enum" in schema:
        assert value in schema["enum"], where
    if "minimum" in schema:
        assert value >= schema["minimum"], where
    if "maximum" in schema:
        assert value <= schema["maximum"], where
    if t == "object":
        props = schema.get("properties", {})
        assert not set(schema.get("required", [])) - set(value), f"{where}: missing"
        assert not set(value) - set(props), f"{where}: unknown {set(value) - set(props)}"
        for k, v in value.items():
            _validate(v, props[k], defs, f"{where}.{k}")
    if t == "array":
        for i, v in enumerate(value):
            _validate(v, schema["items"], defs, f"{where}[{i}]")


def test_channels_use_foxglove_json_schemas_and_messages_validate(run):
    tmp, _, _ = run
    raw = _raw(tmp / "logs" / "sigp_0.mcap")
    seen = set()
    for schema, channel, _, msg in raw:
        assert schema.name == EXPECTED[channel.topic] and schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        js = json.loads(schema.data)
        assert js["type"] == "object" and js["title"] == schema.name
        _validate(msg, js, js["$defs"])
        seen.add(channel.topic)
    assert seen == set(EXPECTED)
    # the check can fail: a wrong type, a missing and an unknown field
    _, _, _, msg = next(x for x in raw if x[1].topic == "/robot")
    js = json_schema("foxglove.PoseInFrame")
    for bad in ({**msg, "frame_id": 3}, {k: v for k, v in msg.items() if k != "pose"}, {**msg, "extra": 1},
                {**msg, "timestamp": {"sec": 0, "nsec": 2_000_000_000}}):
        with pytest.raises(AssertionError):
            _validate(bad, js, js["$defs"])


# Foxglove's own definitions: the protobuf descriptors foxglove-sdk ships
# (a FileDescriptorSet per schema), read with a small wire-format decoder.

def _varint(b, i):
    x = shift = 0
    while True:
        c = b[i]
        i += 1
        x |= (c & 0x7F) << shift
        shift += 7
        if c < 0x80:
            return x, i


def _pb_fields(b):
    i, out = 0, []
    while i < len(b):
        key, i = _varint(b, i)
        wire = key & 7
        if wire == 0:
            v, i = _varint(b, i)
        elif wire == 2:
            n, i = _varint(b, i)
            v, i = b[i:i + n], i + n
        else:
            step = {1: 8, 5: 4}[wire]
            v, i = b[i:i + step], i + step
        out.append((key >> 3, v))
    return out


def _descriptors(fds: bytes) -> dict:
    """{full message name: {field: (label, type, type name)}} of a FileDescriptorSet."""
    msgs = {}
    for num, file_proto in _pb_fields(fds):
        parts = _pb_fields(file_proto) if num == 1 else []
        pkg = next((v.decode() for n, v in parts if n == 2), "")
        for n, dp in parts:
            if n != 4:
                continue
            d = _pb_fields(dp)
            fields = {}
            for k, fp in d:
                if k == 2:
                    f = dict(_pb_fields(fp))
                    fields[f[1].decode()] = (f.get(4), f.get(5), f.get(6, b"").decode().lstrip("."))
            msgs[f"{pkg}.{next(v.decode() for k, v in d if k == 1)}"] = fields
    return msgs


def _check_pb(value, name, msgs, where="$"):
    if name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):  # {sec, nsec} in JSON
        assert set(value) == {"sec", "nsec"} and all(isinstance(v, int) for v in value.values()), where
        return
    fields = msgs[name]
    assert set(value) == set(fields), f"{where} ({name}): {set(value) ^ set(fields)}"
    for k, (label, ftype, tname) in fields.items():
        vals = value[k] if label == 3 else [value[k]]
        if label == 3:
            assert isinstance(value[k], list), f"{where}.{k}"
        for v in vals:
            if ftype == 11:
                _check_pb(v, tname, msgs, f"{where}.{k}")
            elif ftype in (1, 2):
                assert isinstance(v, (int, float)) and not isinstance(v, bool), f"{where}.{k}"
            elif ftype == 8:
                assert isinstance(v, bool), f"{where}.{k}"
            elif ftype == 9:
                assert isinstance(v, str), f"{where}.{k}"
            elif ftype in (3, 4, 5, 7, 13, 14):
                assert isinstance(v, int) and not isinstance(v, bool), f"{where}.{k}"
            else:
                raise AssertionError(f"{where}.{k}: unexpected protobuf type {ftype}")


def test_messages_match_foxglove_sdk_schema_definitions(run):
    fox = pytest.importorskip("foxglove.messages")
    tmp, _, _ = run
    raw = _raw(tmp / "logs" / "sigp_0.mcap")
    defs = {}
    for schema, channel, _, msg in raw:
        short = schema.name.split(".", 1)[1]
        if schema.name not in defs:
            sdk = getattr(fox, short).get_schema()
            assert sdk.name == schema.name  # the name Foxglove recognises
            defs[schema.name] = _descriptors(sdk.data)
        _check_pb(msg, schema.name, defs[schema.name])
        # our JSON schema lists the same fields as Foxglove's definition
        js = json.loads(schema.data)
        assert set(js["properties"]) == set(defs[schema.name][schema.name])
    sdk_scene = defs["foxglove.SceneUpdate"]
    for name, fields in sdk_scene.items():
        short = name.split(".")[-1]
        if name.startswith("foxglove.") and short in json_schema("foxglove.SceneUpdate")["$defs"]:
            assert set(json_schema("foxglove.SceneUpdate")["$defs"][short]["properties"]) == set(fields), name


def test_tube_edges_lie_sigma_off_the_mean_across_the_path():
    mean = np.column_stack([np.linspace(0, 3, 7), np.zeros(7)])  # along +x
    sig = np.linspace(0.1, 0.4, 7)
    left, right = tube_edges(mean, sig)
    np.testing.assert_allclose(left, mean + np.column_stack([np.zeros(7), sig]), atol=1e-12)
    np.testing.assert_allclose(right, mean - np.column_stack([np.zeros(7), sig]), atol=1e-12)
