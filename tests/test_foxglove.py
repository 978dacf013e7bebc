"""Foxglove, ready to open (docs/logging.md, "Viewing in Foxglove"): a run's log carries the
robots' geometry (``/scene``: one primitive per visible MJCF geom, frame-locked to body
frames), those body frames on ``/tf`` (checked against the simulation's own poses), the
force arrows (``/forces``) and the motors (``/master/motors``); the committed layout refers
only to topics and message fields the log has."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin import scenarios
from twin.live import layout as lay
from twin.live.arrows import MIN_FORCE, SCALE, label
from twin.log import read_run
from twin.log.fox import round_view
from twin.log.mcapfile import scan
from twin.log.ticks import TELEOP_LAYOUT as L
from twin.sim.scene import Scene
from twin.teleop.run import DERIVED_EVERY, run_scenario


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fox")
    params = scenarios.parameters("free-motion", [], 0.4, None)
    run_scenario("free-motion", params, out, progress=False)
    return read_run(out / "free-motion.mcap")


@pytest.fixture(scope="module")
def model():
    """The run's scene, built as the loop builds it (its table; the operator's hand, a
    sphere welded to the stylus, when the scenario has a script)."""
    params = scenarios.parameters("free-motion", [], 0.4, None)
    cfg, script, _ = scenarios.get("free-motion").build(params)
    return Scene.load(cfg.table, hand_mass=cfg.grip.hand_mass if script else 0.0).model


def _decoder(run, topic):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    s = scan(run.path)
    ch = next(c for c in s.channels.values() if c.topic == topic)
    name, encoding, data = next(v for v in s.schemas.values() if v[0] == ch.schema_name)
    assert encoding == "protobuf" and ch.message_encoding == "protobuf"
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(data).file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    return lambda b: cls.FromString(b)


def _messages(run, topic):
    dec = _decoder(run, topic)
    return [(t, dec(b)) for t, b in run.raw(topic)]


def _body(model, b):
    return "world" if b == 0 else mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)


def _expected(model):
    """{body frame: {"cubes"|"spheres"|"cylinders": sorted sizes}} from the model, for the
    geoms in MuJoCo's default visible groups 0-2."""
    G = mujoco.mjtGeom
    out: dict[str, dict[str, list]] = {}
    for g in range(model.ngeom):
        if model.geom_group[g] > 2:
            continue
        e = out.setdefault(_body(model, int(model.geom_bodyid[g])),
                           {"cubes": [], "spheres": [], "cylinders": []})
        t, s = int(model.geom_type[g]), model.geom_size[g]
        if t == G.mjGEOM_BOX:
            e["cubes"].append(tuple(2 * s))
        elif t == G.mjGEOM_SPHERE:
            e["spheres"].append((2 * s[0],) * 3)
        elif t == G.mjGEOM_CYLINDER:
            e["cylinders"].append((2 * s[0], 2 * s[0], 2 * s[1]))
        elif t == G.mjGEOM_CAPSULE:
            e["cylinders"].append((2 * s[0], 2 * s[0], 2 * s[1]))
            e["spheres"] += [(2 * s[0],) * 3] * 2
        elif t == G.mjGEOM_PLANE:
            e["cubes"].append((2 * s[0], 2 * s[1], 0.001))
        else:
            raise AssertionError(f"geom type {t}: the test expects none in this model")
    return {k: {kind: sorted(np.round(v, 9).tolist()) for kind, v in e.items()}
            for k, e in out.items()}


def test_scene_entities_match_the_models_geoms(run, model):
    msgs = _messages(run, "/scene")
    assert len(msgs) == 1 and msgs[0][0] == 0  # once, at the start
    ents = msgs[0][1].entities
    got = {}
    for e in ents:
        assert e.frame_locked and e.id == f"geoms:{e.frame_id}"
        got[e.frame_id] = {kind: sorted(np.round([(p.size.x, p.size.y, p.size.z)
                                                  for p in getattr(e, kind)], 9).tolist())
                           for kind in ("cubes", "spheres", "cylinders")}
    want = _expected(model)
    assert got == want
    n_visible = sum(1 for g in range(model.ngeom) if model.geom_group[g] <= 2)
    assert sum(len(e.metadata[0].value.split(",")) for e in ents) == n_visible
    # a geom's primitive sits at the geom's pose in its body (one box: the table top)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
    top = next(c for e in ents if e.frame_id == "world" for c in e.cubes
               if np.allclose([c.size.x, c.size.y, c.size.z], 2 * model.geom_size[g]))
    assert [top.pose.position.x, top.pose.position.y, top.pose.position.z] == \
        pytest.approx(model.geom_pos[g].tolist())


def _tf_at(msgs, t_ns):
    """{child: (parent, translation, quaternion wxyz)} of every transform stamped t_ns."""
    out = {}
    for t, m in msgs:
        if t == t_ns:
            for tr in m.transforms:
                out[tr.child_frame_id] = (tr.parent_frame_id,
                                          np.array([tr.translation.x, tr.translation.y,
                                                    tr.translation.z]),
                                          np.array([tr.rotation.w, tr.rotation.x,
                                                    tr.rotation.y, tr.rotation.z]))
    return out


def _in_world(tf, frame):
    p, q = np.zeros(3), np.array([1.0, 0, 0, 0])
    chain = []
    while frame != "world":
        parent, t, r = tf[frame]
        chain.append((t, r))
        frame = parent
    for t, r in reversed(chain):
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, q)
        p = p + R.reshape(3, 3) @ t
        q2 = np.zeros(4)
        mujoco.mju_mulQuat(q2, q, r)
        q = q2
    return p, q


def test_body_frames_on_tf_carry_the_simulated_poses(run, model):
    tf = _messages(run, "/tf")
    ents = _messages(run, "/scene")[0][1].entities
    pub = run.rows()[run.published()]
    assert len({t for t, _ in tf}) == len(pub)  # every published row has its /tf
    body = run.rows()[run.published(every=DERIVED_EVERY)]  # and every third the body frames
    assert len({t for t, m in tf if len(m.transforms) > 4}) == len(body)
    assert 3 * len(body) == pytest.approx(len(pub), abs=3)
    row = body[len(body) // 2]
    frames = _tf_at(tf, int(round(row[0] * 1e9)))
    for e in ents:  # every entity's frame reaches the world through /tf
        if e.frame_id != "world":
            _in_world(frames, e.frame_id)
    # the stylus and tool sites, through the body frames, are where the simulation put them
    # (its /master/stylus and /slave/pose, in the base frames of the static /tf)
    for site, topic, base in (("master/stylus", "/master/stylus", "master_base"),
                              ("slave/tool", "/slave/pose", "slave_base")):
        s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        pb, qb = _in_world(frames, _body(model, int(model.site_bodyid[s])))
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, qb)
        p_site = pb + R.reshape(3, 3) @ model.site_pos[s]
        pB, qB = _in_world(frames, base)
        RB = np.zeros(9)
        mujoco.mju_quat2Mat(RB, qB)
        c = L.column(topic, "pose.position")
        want = pB + RB.reshape(3, 3) @ row[c:c + 3]
        assert p_site == pytest.approx(want, abs=2e-6)  # float32 precision of /tf copies


def test_force_arrows_follow_the_logged_forces(run):
    msgs = _messages(run, "/forces")
    pub = run.rows()[run.published(every=DERIVED_EVERY)]
    assert len(msgs) == len(pub)
    drawn = set()
    for (t, m), row in zip(msgs, pub, strict=True):
        assert t == int(round(row[0] * 1e9))
        for e in m.entities:
            topic = "/master/wrench_cmd" if e.id == "force:master" else "/slave/wrench"
            c = L.column(topic, "force")
            f = row[c:c + 3]
            assert e.frame_id == L.topic(topic).frame
            if np.linalg.norm(f) < MIN_FORCE[e.id]:
                assert not e.arrows
                continue
            a = e.arrows[0]
            assert a.shaft_length + a.head_length == pytest.approx(SCALE[e.id] * np.linalg.norm(f))
            q = a.pose.orientation
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, np.array([q.w, q.x, q.y, q.z]))
            assert R.reshape(3, 3)[:, 0] == pytest.approx(f / np.linalg.norm(f), abs=1e-9)
            assert e.texts[0].text == label(np.linalg.norm(f)) == f"{np.linalg.norm(f):.3g} N"
            drawn.add(e.id)
        ts = m.entities[0].timestamp  # whole nanoseconds, never a second early
        assert ts.seconds * 10**9 + ts.nanos == t
    assert "force:slave" in drawn


def test_the_master_s_hundredths_of_a_newton_draw_a_readable_arrow(run):
    """The master renders the slave's force times force_scale (0.023): 0.05 N draws 12.5 mm
    with a three-digit label; below 2.3 mN only the label."""
    from twin.live.arrows import ForceArrows

    rows = np.zeros((2, L.width))
    rows[:, 0] = [1.9999999999998905, 2.5]  # a loop time just under a whole second
    c = L.column("/master/wrench_cmd", "force")
    rows[0, c:c + 3] = [0.0, 0.05, 0.0]
    rows[1, c:c + 3] = [0.001, 0.0, 0.0]
    dec = _decoder(run, "/forces")  # the log's own schema
    first, second = (dec(b) for b in ForceArrows().messages(rows))
    m = next(e for e in first.entities if e.id == "force:master")
    (a,) = m.arrows
    assert a.shaft_length + a.head_length == pytest.approx(0.25 * 0.05)
    assert m.texts[0].text == "0.05 N"
    assert (m.timestamp.seconds, m.timestamp.nanos) == (2, 0)  # not 1 s early
    m2 = next(e for e in second.entities if e.id == "force:master")
    assert not m2.arrows and m2.texts[0].text == "0.001 N"


def test_motors_topic_carries_the_currents(run):
    msgs = _messages(run, "/master/motors")
    pub = run.rows()[run.published()]
    c = L.column("/master/motors", "current")
    got = np.array([list(m.current) for _, m in msgs])
    assert list(msgs[0][1].name) == list(L.topic("/master/motors").names)
    np.testing.assert_array_equal(got, round_view(pub[:, c:c + 7]))


def _resolve(msg, path: str):
    """Walk a Foxglove message path (``pose.position.x``, ``joints[0].position``)."""
    v = msg
    for part in path.split("."):
        name, _, index = part.partition("[")
        v = getattr(v, name)
        if index:
            v = v[int(index.rstrip("]"))]
    return v


def test_layout_refers_only_to_what_the_log_has(run):
    committed = json.loads(Path(lay.LAYOUT_FILE).read_text())
    assert committed == lay.layout()  # regenerate: python -m twin.live.layout
    refs = lay.topics(committed)
    assert {"/scene", "/forces", "/tf", "/master/motors", "/slave/pose_cmd"} <= set(refs)
    for topic, paths in refs.items():
        assert topic in run.channels, topic
        if paths:
            _, msg = _messages(run, topic)[-1]
            for p in paths:
                assert isinstance(_resolve(msg, p), float), (topic, p)
