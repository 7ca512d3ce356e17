"""The shipped Panda-behind-a-post scenario (problems/panda_post.py): its demonstrations pass
the post on the side of their target and keep the clearance, both checked without tdmp's
kinematics or sphere model (Pinocchio's forward kinematics, coal's mesh distances)."""

import numpy as np
import pytest
from helpers import needs_robots

import tdmp

pytestmark = needs_robots


@pytest.fixture(scope="module")
def scenario():
    return tdmp.scenarios.load_scenario("panda_post")


def pinocchio_points(arm, trajectories):
    """The joint origins and the tip, (n, T, 8, 3), by Pinocchio from the URDF."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(arm.urdf))
    data = model.createData()
    q = pin.neutral(model)
    for name, value in arm.frozen.items():
        q[model.idx_qs[model.getJointId(name)]] = value
    joints = [model.getJointId(name) for name in arm.joint_names]
    indices = [model.idx_qs[j] for j in joints]
    tip = model.getFrameId(arm.tip_link)
    out = np.empty(trajectories.shape[:-1] + (len(joints) + 1, 3))
    for index in np.ndindex(*trajectories.shape[:-1]):
        q[indices] = trajectories[index]
        pin.framesForwardKinematics(model, data, q)
        out[index][:-1] = [data.oMi[j].translation for j in joints]
        out[index][-1] = data.oMf[tip].translation
    return out


def test_demonstrations_pass_the_post_on_the_side_of_their_target(scenario):
    problem, post_x = scenario["problem"], scenario["POST_X"]
    demos, arm = problem.demos, problem.task.task_space
    assert 8 <= demos.n_demos <= 12 and demos.times[-1] == 2.0 and len(demos.times) == 100
    sides = np.sign(demos.queries[:, 0])
    assert set(sides) == {-1.0, 1.0}                    # targets on both sides of the post
    points = pinocchio_points(arm, demos.trajectories)
    tips = points[..., -1, :]
    np.testing.assert_allclose(tips[:, -1], [scenario["task_goal"](q) for q in demos.queries],
                               atol=1e-6)
    for i, side in enumerate(sides):
        # The hand goes from in front of the post to behind it, on the target's side.
        first = np.argmax(tips[i, :, 0] >= post_x)
        assert tips[i, 0, 0] < post_x and np.sign(tips[i, first, 1]) == side
        # At the end the arm itself (the chain of joint origins) wraps round the post on
        # that side: wherever a link crosses the post's x, it does so on the target's side.
        chain = points[i, -1]
        for a, b in zip(chain[:-1], chain[1:]):
            if (a[0] - post_x) * (b[0] - post_x) < 0:
                y = a[1] + (post_x - a[0]) / (b[0] - a[0]) * (b[1] - a[1])
                assert np.sign(y) == side and abs(y) > scenario["POST_RADIUS"]


def test_demonstrations_keep_the_clearance_by_the_meshes(scenario):
    from tdmp.robots.mesh_check import mesh_report

    task, demos = scenario["problem"].task, scenario["problem"].demos
    report = mesh_report(task, demos.trajectories, demos.queries)
    assert np.all(report["clear"]) and report["mesh"].min() >= task.clearance
    # the sphere model is conservative: its clearance is below the meshes'
    assert np.all(report["spheres"] <= report["mesh"])
