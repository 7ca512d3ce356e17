"""SerialArm: kinematics against closed forms and Pinocchio, the sphere model against the
meshes, the constraint rows in numpy against CasADi and finite differences."""

import casadi as ca
import numpy as np
import pytest
from helpers import needs_robots

import tdmp
from tdmp.problem.constraints import ConstraintRows
from tdmp.robots.serial_arm import SerialArm
from tdmp.robots.spheres import fit_link_spheres, subdivide
from tdmp.robots.urdf import rpy_matrix

TWO_LINK = """\
<robot name="two_link">
  <link name="base"/>
  <link name="upper">
    <collision><origin xyz="0 0 0.25"/><geometry><box size="0.1 0.1 0.5"/></geometry>
    </collision>
  </link>
  <link name="lower">
    <collision><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.08 0.08 0.4"/></geometry></collision>
  </link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="lower"/><origin xyz="0 0 0.5"/>
    <axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5"/>
  </joint>
  <joint name="wrist" type="fixed">
    <parent link="lower"/><child link="tip"/><origin xyz="0.4 0 0"/>
  </joint>
</robot>
"""


@pytest.fixture
def two_link(tmp_path):
    path = tmp_path / "two_link.urdf"
    path.write_text(TWO_LINK)
    return SerialArm.from_urdf(path, "base", "tip")


def test_two_link_forward_kinematics_is_the_closed_form(two_link, rng):
    q = rng.uniform(-1.4, 1.4, size=(20, 2))
    a, b = q[:, 0], q[:, 1]
    # shoulder about z at height 0.1, elbow about y at 0.6, forearm 0.4 along x
    expected = np.stack([0.4 * np.cos(b) * np.cos(a), 0.4 * np.cos(b) * np.sin(a),
                         0.6 - 0.4 * np.sin(b)], axis=1)
    np.testing.assert_allclose(two_link.forward(q), expected, atol=1e-12)
    assert two_link.joint_names == ("shoulder", "elbow")
    np.testing.assert_array_equal(two_link.lower, [-2, -1.5])
    np.testing.assert_array_equal(two_link.home, [0, 0])


def test_two_link_spheres_contain_their_boxes(two_link, rng):
    q = rng.uniform(-1.4, 1.4, size=(10, 2))
    centers = two_link.sphere_positions(q)
    rotations, positions = two_link.frames(q)
    for link, frame, size, offset in (("upper", 1, (0.1, 0.1, 0.5), (0, 0, 0.25)),
                                      ("lower", 2, (0.4, 0.08, 0.08), (0.2, 0, 0))):
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                            for sz in (-1, 1)]) * np.array(size) / 2 + offset
        members = [i for i, name in enumerate(two_link.sphere_links) if name == link]
        for k in range(len(q)):
            world = corners @ rotations[k, frame].T + positions[k, frame]
            gaps = (np.linalg.norm(world[:, None] - centers[k, members][None], axis=2)
                    - two_link.sphere_radii[members])
            assert np.all(gaps.min(axis=1) <= 1e-12)


def test_jacobians_match_finite_differences(two_link, rng):
    q = rng.uniform(-1.4, 1.4, size=(6, 2))
    h = 1e-6
    for value, jacobian in ((two_link.forward, two_link.jacobian),
                            (two_link.sphere_positions, two_link.sphere_jacobian)):
        fd = np.stack([(value(q + h * e) - value(q - h * e)) / (2 * h) for e in np.eye(2)],
                      axis=-1)
        np.testing.assert_allclose(jacobian(q), fd, atol=1e-8)


def test_casadi_kinematics_equal_numpy(two_link, rng):
    q = rng.uniform(-1.4, 1.4, size=(7, 2))
    sym = ca.MX.sym("q", 7, 2)
    tip = ca.Function("tip", [sym], [ca.horzcat(*two_link.forward_casadi(sym))])
    np.testing.assert_allclose(np.asarray(tip(q)), two_link.forward(q), atol=1e-14)
    spheres = two_link.sphere_positions_casadi(sym)
    f = ca.Function("s", [sym], [ca.horzcat(*[ca.horzcat(*p) for p in spheres])])
    got = np.asarray(f(q)).reshape(7, two_link.n_spheres, 3)
    np.testing.assert_allclose(got, two_link.sphere_positions(q), atol=1e-14)


def test_inverse_kinematics_reaches_targets_within_limits(two_link, rng):
    q = rng.uniform(-1.0, 1.0, size=(5, 2))
    targets = two_link.forward(q)
    solved = two_link.inverse(targets, initial=np.zeros(2))
    np.testing.assert_allclose(two_link.forward(solved), targets, atol=1e-8)
    assert np.all(solved >= two_link.lower) and np.all(solved <= two_link.upper)
    with pytest.raises(tdmp.TdmpError, match="did not reach"):
        two_link.inverse([2.0, 0.0, 0.0])


def test_inverse_kinematics_goals_are_the_same_solved_alone_or_in_a_batch(two_link, rng):
    """A batch's points that converge stop where they would alone: every goal is the one
    its query gets by itself, to the last bit, in any order and with repeats; a batch with
    an unreachable target names that query."""
    q = rng.uniform(-1.0, 1.0, size=(12, 2))
    targets = two_link.forward(q)

    def target(query):
        return targets[int(query[0])]

    queries = np.arange(12.0)[:, None]
    alone = tdmp.InverseKinematicsGoal(two_link, target, initial=np.zeros(2))
    singly = np.stack([alone(query) for query in queries])
    batched = tdmp.InverseKinematicsGoal(two_link, target, initial=np.zeros(2))
    batched(queries[5])                                   # one solved before the batch
    order = rng.permutation(12)
    together = batched.solve_many(np.concatenate([queries[order], queries[:3]]))
    assert np.array_equal(together[:12], singly[order])
    assert np.array_equal(together[12:], singly[:3])
    np.testing.assert_allclose(two_link.forward(together[:12]), targets[order], atol=1e-8)
    task = tdmp.Task(start=np.zeros(2), goal=batched, query_bounds=[(0, 11)],
                     task_space=two_link)
    assert np.array_equal(task.points_for(task.goal, queries, "goal"), singly)
    far = tdmp.InverseKinematicsGoal(
        two_link, lambda query: [2.0, 0.0, 0.0] if query[0] == 2 else targets[int(query[0])])
    with pytest.raises(tdmp.TdmpError, match=r"InverseKinematicsGoal at query \(2\): "
                                             r"inverse kinematics: the tip did not reach"):
        far.solve_many(queries[:4])
    assert batched.solve_many(np.zeros((0, 1))).shape == (0, 2)
    with pytest.raises(tdmp.TdmpError, match="solve_many queries: expected 2 dimension"):
        batched.solve_many(np.array([1.0, 0.5]))      # one query a row, not a flat list


def test_fit_link_spheres_covers_every_triangle(rng):
    triangles = rng.normal(size=(40, 3, 3)) * [0.5, 0.1, 0.1]
    centers, radii = fit_link_spheres(triangles, 4)
    # each piece of each (subdivided) triangle lies in one sphere: check dense samples
    pieces = subdivide(triangles, 0.01)
    samples = pieces.mean(axis=1)
    gaps = np.linalg.norm(samples[:, None] - centers[None], axis=2) - radii
    assert np.all(gaps.min(axis=1) <= 1e-12)
    assert np.allclose(subdivide(triangles, 0.05).mean(axis=1).mean(), samples.mean(), atol=1)


def test_rpy_is_urdf_convention():
    np.testing.assert_allclose(rpy_matrix([0, 0, np.pi / 2]) @ [1, 0, 0], [0, 1, 0],
                               atol=1e-15)
    np.testing.assert_allclose(rpy_matrix([np.pi / 2, 0, 0]) @ [0, 1, 0], [0, 0, 1],
                               atol=1e-15)


@pytest.mark.parametrize("text, match", [
    ("<robot><joint name='j' type='planar'/></robot>", "not supported"),
    ("<robot><joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint>"
     "</robot>", "needs <limit"),
    ("<notarobot/>", "not a URDF"),
    ("<robot", "not a readable URDF"),
])
def test_bad_urdf_is_one_line_error(tmp_path, text, match):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(tdmp.TdmpError, match=match):
        SerialArm.from_urdf(path, "a", "b")


def test_missing_chain_is_named(tmp_path):
    path = tmp_path / "two_link.urdf"
    path.write_text(TWO_LINK)
    with pytest.raises(tdmp.TdmpError, match="no chain from 'base' to 'nowhere'"):
        SerialArm.from_urdf(path, "base", "nowhere")


# ----------------------------------------------------------------------------- rows
def test_constraint_rows_numpy_equals_casadi_and_finite_differences(two_link, rng):
    obstacles = [tdmp.Sphere((0.3, 0.1, 0.7), 0.1),
                 tdmp.Box((0.0, 0.4, 0.3), (0.2, 0.05, 0.3))]
    rows = ConstraintRows(two_link, obstacles, clearance=0.05)
    q = rng.uniform(-1.4, 1.4, size=(9, 2))
    values, grads = rows.values_and_gradients(q)
    assert values.shape == (3, 9) and grads.shape == (3, 9, 2)
    sym = ca.MX.sym("q", 9, 2)
    f = ca.Function("rows", [sym], [ca.horzcat(*rows.casadi(sym))])
    np.testing.assert_allclose(np.asarray(f(q)).T, values, atol=1e-12)
    h = 1e-6
    fd = np.stack([(rows.values(q + h * e) - rows.values(q - h * e)) / (2 * h)
                   for e in np.eye(2)], axis=-1)
    np.testing.assert_allclose(grads, fd, atol=1e-6)
    # the smooth minimum bounds the spheres' smallest distance from below, within log(S)/k
    hard = np.stack([np.min(o.signed_distance(two_link.sphere_positions(q))
                            - two_link.sphere_radii, axis=-1) for o in obstacles])
    assert np.all(values[:2] <= hard + 1e-12)
    assert np.all(values[:2] >= hard - np.log(two_link.n_spheres) / two_link.softmin_sharpness)
    # the limit row: at or above the clearance exactly inside the limits
    outside = np.array([[2.1, 0.0], [0.0, -1.6], [1.99, 1.49]])
    limit = rows.values(outside)[2]
    assert limit[0] < 0.05 and limit[1] < 0.05 and limit[2] >= 0.05 - np.log(4) / 100


# ----------------------------------------------------------------------------- the Panda
@needs_robots
def test_panda_kinematics_match_pinocchio(rng):
    import pinocchio as pin

    from tdmp.robots.panda import panda, panda_urdf

    arm = panda()
    assert arm.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    model = pin.buildModelFromUrdf(str(panda_urdf()))
    data = model.createData()
    tcp = model.getFrameId("panda_hand_tcp")
    q = rng.uniform(arm.lower, arm.upper, size=(30, 7))
    sym = ca.MX.sym("q", 30, 7)
    tip_casadi = np.asarray(ca.Function("tip", [sym], [ca.horzcat(*arm.forward_casadi(sym))])(q))
    tip = arm.forward(q)
    for k in range(len(q)):
        pin.framesForwardKinematics(model, data, np.concatenate([q[k], [0.0, 0.0]]))
        np.testing.assert_allclose(tip[k], data.oMf[tcp].translation, atol=1e-9)
        jac = pin.computeFrameJacobian(model, data, np.concatenate([q[k], [0.0, 0.0]]), tcp,
                                       pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(arm.jacobian(q[k]), jac[:3, :7], atol=1e-9)
    np.testing.assert_allclose(tip_casadi, tip, atol=1e-9)
    np.testing.assert_array_equal(arm.lower, [model.lowerPositionLimit[i] for i in range(7)])


@needs_robots
def test_panda_spheres_contain_every_mesh_vertex(rng):
    """Pinocchio and coal load the meshes (not our STL reader); every vertex of every
    collision geometry, at random configurations, lies in a sphere of its own link."""
    import pinocchio as pin

    from tdmp.robots.panda import panda, panda_urdf, robot_data_dir

    arm = panda()
    model, collision, _ = pin.buildModelsFromUrdf(str(panda_urdf()), str(robot_data_dir()))
    data, cdata = model.createData(), collision.createData()
    links = np.array(arm.sphere_links)
    for q in rng.uniform(arm.lower, arm.upper, size=(5, 7)):
        full = np.concatenate([q, [0.0, 0.0]])
        pin.updateGeometryPlacements(model, data, collision, cdata, full)
        centers = arm.sphere_positions(q)
        for index, geometry in enumerate(collision.geometryObjects):
            link = model.frames[geometry.parentFrame].name
            placement = cdata.oMg[index]
            shape = geometry.geometry
            if hasattr(shape, "vertices"):
                local = np.asarray(shape.vertices())
            else:   # a finger's box
                local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                  for sz in (-1, 1)]) * np.asarray(shape.halfSide)
            world = local @ placement.rotation.T + placement.translation
            members = links == link
            gaps = (np.linalg.norm(world[:, None] - centers[members][None], axis=2)
                    - arm.sphere_radii[members])
            assert np.all(gaps.min(axis=1) <= 1e-9), (link, float(gaps.min(axis=1).max()))


def test_arm_rows_are_the_smooth_minimum_of_the_numpy_sphere_model(two_link, rng):
    """The rows of an arm come from one SX function (for numpy and CasADi alike); here they
    are recomputed from the numpy sphere positions and the obstacles' numpy distances."""
    obstacles = [tdmp.Sphere((0.3, 0.1, 0.7), 0.1), tdmp.Box((0.0, 0.4, 0.3), (0.2, 0.05, 0.3))]
    rows = ConstraintRows(two_link, obstacles, clearance=0.05)
    q = rng.uniform(-1.4, 1.4, size=(3, 5, 2))
    values = rows.values(q)
    assert values.shape == (3, 3, 5)
    centers = two_link.sphere_positions(q)
    k = two_link.softmin_sharpness
    for o, obstacle in enumerate(obstacles):
        d = obstacle.signed_distance(centers) - two_link.sphere_radii      # (3, 5, S)
        low = d.min(axis=-1)
        smooth = low - np.log(np.exp(-k * (d - low[..., None])).sum(axis=-1)) / k
        np.testing.assert_allclose(values[:, o], smooth, atol=1e-12)
    margins = np.concatenate([q - two_link.lower, two_link.upper - q], axis=-1)
    low = margins.min(axis=-1)
    smooth = low - np.log(np.exp(-100 * (margins - low[..., None])).sum(axis=-1)) / 100
    np.testing.assert_allclose(values[:, 2], 0.05 + smooth, atol=1e-12)


def _urdf(tmp_path, body, name="t.urdf"):
    path = tmp_path / name
    path.write_text(f"<robot name='t'>{body}</robot>")
    return path


J1 = ("<joint name='j1' type='revolute'><parent link='l0'/><child link='l1'/>"
      "<axis xyz='0 0 1'/><limit lower='-1' upper='1'/></joint>")
BOX = "<collision><geometry><box size='0.1 0.1 0.1'/></geometry></collision>"


@pytest.mark.parametrize("body, match", [
    ("<link name='l0'/><link name='l0'/><link name='l1'/>" + J1, "link names used twice"),
    ("<link name='l0'/><link name='l1'/>" + J1 + J1, "used twice"),
    ("<link name='l0'/><link name='l1'/><link name='l2'/>" + J1
     + J1.replace("j1", "j2").replace("'l0'", "'l2'"), "already has a parent joint"),
    ("<link name='l0'/><link name='l1'/>" + J1.replace("</joint>", "<mimic joint='x'/></joint>"),
     "mimics another joint"),
    ("<link name='l0'/><link name='l1'/>" + J1.replace("lower='-1' upper='1'", ""),
     "needs lower= and upper="),
    ("<link name='l0'/><link name='l1'><collision><geometry><box/></geometry></collision>"
     "</link>" + J1, "without a size"),
    ("<link name='l0'/><link name='l1'><collision><geometry><mesh/></geometry></collision>"
     "</link>" + J1, "without a filename"),
    ("<link name='l0'/><link name='l1'><collision><origin xyz='1e200 0 0'/><geometry>"
     "<box size='1 1 1'/></geometry></collision></link>" + J1, "too large"),
])
def test_invalid_urdf_trees_are_refused(tmp_path, body, match):
    with pytest.raises(tdmp.TdmpError, match=match):
        SerialArm.from_urdf(_urdf(tmp_path, body), "l0", "l1")


def test_bad_meshes_are_refused_with_their_file(tmp_path):
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"\0" * 80 + (0).to_bytes(4, "little"))
    ascii_bad = tmp_path / "bad.stl"
    ascii_bad.write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0.1 0.0\nendloop\n")
    for mesh, match in ((empty, "no triangles"), (ascii_bad, "not an STL")):
        body = (f"<link name='l0'/><link name='l1'><collision><geometry><mesh "
                f"filename='{mesh}'/></geometry></collision></link>" + J1)
        with pytest.raises(tdmp.TdmpError, match=match):
            SerialArm.from_urdf(_urdf(tmp_path, body), "l0", "l1")
    good = tmp_path / "good.stl"
    good.write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                    "vertex 0 1 0\nendloop\nendfacet\nendsolid x\n")
    body = (f"<link name='l0'/><link name='l1'><collision><geometry><mesh filename='{good}' "
            f"scale='1e160 1e160 1e160'/></geometry></collision></link>" + J1)
    with pytest.raises(tdmp.TdmpError, match="too large"):
        SerialArm.from_urdf(_urdf(tmp_path, body), "l0", "l1")


def test_arm_arguments_are_checked(tmp_path, two_link):
    path = _urdf(tmp_path, "<link name='l0'/><link name='l1'>" + BOX + "</link>" + J1)
    for kwargs, match in (({"max_spheres": 0}, "max_spheres"),
                          ({"sphere_width": float("nan")}, "sphere_width"),
                          ({"frozen": {"j1": 0.5}}, "a joint of the chain"),
                          ({"frozen": {"nope": 0.5}}, "does not have"),
                          ({"frozen": [1, 2]}, "expected a dict"),
                          ({"spheres_per_link": {"l1": 0}}, "spheres_per_link"),
                          ({"home": [5.0]}, "beyond its limits")):
        with pytest.raises(tdmp.TdmpError, match=match):
            SerialArm.from_urdf(path, "l0", "l1", **kwargs)
    # inverse kinematics from a start beyond the limits stays within them
    q = two_link.inverse(two_link.forward(np.array([0.3, 0.2])), initial=np.array([3.0, 0.0]))
    assert np.all(q >= two_link.lower) and np.all(q <= two_link.upper)
    with pytest.raises(tdmp.TdmpError, match="max_iterations"):
        two_link.inverse([0.3, 0, 0.6], max_iterations=0)
    with pytest.raises(tdmp.TdmpError, match="3-D obstacle"):
        two_link.clearance(np.zeros(2), [tdmp.Circle((0.3, 0.0), 0.1)])
    bare = SerialArm.from_urdf(_urdf(tmp_path, "<link name='l0'/><link name='l1'/>" + J1,
                                     "bare.urdf"), "l0", "l1")
    with pytest.raises(tdmp.TdmpError, match="no collision spheres"):
        tdmp.Task(start=np.zeros(1), obstacles=[tdmp.Sphere((1, 0, 0), 0.1)],
                  query_bounds=[(0, 1)], task_space=bare)
