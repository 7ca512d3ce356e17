"""tdmp.pose: quaternions (w, x, y, z) against scipy, the quaternion DMP against an
independent integration of Ude et al.'s equations, imitation, arrival and bad inputs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

import tdmp
from tdmp.pose import (
    CartesianDMP,
    QuaternionDMP,
    from_rotation_matrix,
    from_rotation_vector,
    normalise,
    orientation_angle,
    quaternion_conjugate,
    quaternion_exp,
    quaternion_log,
    quaternion_product,
    rotation_matrix,
    rotation_vector,
    sign_continuous,
)
from tdmp.util.validation import TdmpError


# ---------------------------------------------------------------- scipy's (x, y, z, w)
def to_scipy(q):
    """(w, x, y, z) -> scipy's (x, y, z, w)."""
    q = np.asarray(q)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def from_scipy(rotation):
    """A scipy Rotation -> (w, x, y, z)."""
    xyzw = rotation.as_quat()
    return np.concatenate([xyzw[..., 3:], xyzw[..., :3]], axis=-1)


def scipy_angle(p, q):
    """Angle between orientations (w, x, y, z), computed by scipy."""
    return (Rotation.from_quat(to_scipy(p)) * Rotation.from_quat(to_scipy(q)).inv()).magnitude()


def same_rotation(p, q):
    """|dot(p, q)| of unit quaternions: 1 when they are the same rotation."""
    return np.abs(np.sum(np.asarray(p) * np.asarray(q), axis=-1))


ROTATIONS = Rotation.random(500, random_state=1)
OTHERS = Rotation.random(500, random_state=2)


# ---------------------------------------------------------------- quaternion utilities
def test_convention_is_scalar_first():
    # a quarter turn about z: (cos 45, 0, 0, sin 45) in (w, x, y, z)
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    assert np.allclose(rotation_matrix(q) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    assert np.allclose(rotation_vector(q), [0.0, 0.0, np.pi / 2])
    assert np.allclose(from_scipy(Rotation.from_rotvec([0, 0, np.pi / 2])), q)


def test_product_conjugate_and_matrices_agree_with_scipy():
    p, q = from_scipy(ROTATIONS), from_scipy(OTHERS)
    product = quaternion_product(p, q)
    assert np.allclose(same_rotation(product, from_scipy(ROTATIONS * OTHERS)), 1.0,
                       atol=1e-12)
    assert np.allclose(same_rotation(quaternion_conjugate(p), from_scipy(ROTATIONS.inv())),
                       1.0, atol=1e-12)
    assert np.abs(rotation_matrix(p) - ROTATIONS.as_matrix()).max() < 1e-12
    back = from_rotation_matrix(ROTATIONS.as_matrix())
    assert np.all(back[:, 0] >= 0)
    assert np.allclose(same_rotation(back, p), 1.0, atol=1e-12)
    # the product of a quaternion and its conjugate is the identity
    assert np.allclose(quaternion_product(p, quaternion_conjugate(p)), [1, 0, 0, 0],
                       atol=1e-12)


def test_rotation_vectors_and_angles_agree_with_scipy():
    p, q = from_scipy(ROTATIONS), from_scipy(OTHERS)
    # both representatives give scipy's (shortest) rotation vector
    assert np.abs(rotation_vector(p) - ROTATIONS.as_rotvec()).max() < 1e-12
    assert np.abs(rotation_vector(-p) - ROTATIONS.as_rotvec()).max() < 1e-12
    vectors = ROTATIONS.as_rotvec()
    assert np.allclose(same_rotation(from_rotation_vector(vectors), p), 1.0, atol=1e-12)
    reference = scipy_angle(p, q)
    assert np.abs(orientation_angle(p, q) - reference).max() < 1e-12
    assert np.abs(orientation_angle(-p, q, degrees=True) - np.degrees(reference)).max() < 1e-10


def test_log_is_half_the_rotation_vector_and_keeps_the_hemisphere():
    p = from_scipy(ROTATIONS)
    p = np.where(p[:, :1] < 0, -p, p)                       # w >= 0
    angle = ROTATIONS.magnitude()
    assert np.abs(2 * quaternion_log(p) - ROTATIONS.as_rotvec()).max() < 1e-12
    # log(-q): the same rotation the long way round, angle 2 pi - angle about the same axis
    long_way = 2 * quaternion_log(-p)
    assert np.allclose(np.linalg.norm(long_way, axis=1), 2 * np.pi - angle, atol=1e-12)
    assert np.allclose(np.cross(long_way, ROTATIONS.as_rotvec()), 0.0, atol=1e-9)
    # exp inverts log on both hemispheres
    assert np.abs(quaternion_exp(quaternion_log(p)) - p).max() < 1e-12
    assert np.abs(quaternion_exp(quaternion_log(-p)) + p).max() < 1e-12
    # identity and its antipode
    assert np.array_equal(quaternion_log([1.0, 0, 0, 0]), [0.0, 0.0, 0.0])
    assert np.allclose(quaternion_exp(quaternion_log([-1.0, 0, 0, 0])), [-1, 0, 0, 0])


def test_tiny_rotations_keep_their_precision():
    r = np.array([1e-12, -2e-13, 3e-12])
    q = from_rotation_vector(r)
    assert np.allclose(rotation_vector(q), r, rtol=1e-10, atol=0)
    assert np.isclose(orientation_angle(q, [1.0, 0, 0, 0]), np.linalg.norm(r), rtol=1e-10)


def test_sign_continuity_against_a_loop():
    rng = np.random.default_rng(4)
    times = np.linspace(0, 1, 50)
    path = from_rotation_vector(np.outer(times, [0.5, 3.0, -1.0]))    # passes w = 0
    flipped = path * rng.choice([-1.0, 1.0], size=(50, 1))
    out = sign_continuous(flipped)
    expected = flipped.copy()
    for t in range(1, 50):
        if expected[t] @ expected[t - 1] < 0:
            expected[t] = -expected[t]
    assert np.abs(out - expected).max() < 1e-15           # (normalised: rounding only)
    assert np.all(np.sum(out[1:] * out[:-1], axis=1) > 0)
    # batched over leading axes
    both = sign_continuous(np.stack([flipped, -flipped]))
    assert np.abs(both[0] - expected).max() < 1e-15
    assert np.abs(both[1] + expected).max() < 1e-15


QUATERNIONS = hnp.arrays(np.float64, (4,), elements=st.floats(-10, 10)).filter(
    lambda q: np.linalg.norm(q) > 1e-3)
VECTORS = hnp.arrays(np.float64, (3,), elements=st.floats(-3, 3)).filter(
    lambda u: np.linalg.norm(u) < np.pi - 1e-6)
FUZZ = settings(max_examples=200, deadline=None)


@FUZZ
@given(QUATERNIONS)
def test_normalise_gives_the_unit_quaternion_of_the_same_direction(q):
    unit = normalise(q)
    assert abs(np.linalg.norm(unit) - 1.0) < 1e-14
    assert np.allclose(unit * np.linalg.norm(q), q, atol=1e-12)


@FUZZ
@given(QUATERNIONS)
def test_exp_of_log_is_the_unit_quaternion(q):
    assert np.allclose(quaternion_exp(quaternion_log(q)), normalise(q), atol=1e-12)
    vector = rotation_vector(q)
    assert np.linalg.norm(vector) <= np.pi + 1e-12
    assert same_rotation(from_rotation_vector(vector), normalise(q)) > 1 - 1e-12


@FUZZ
@given(VECTORS)
def test_log_of_exp_is_the_vector_below_a_half_turn(u):
    # |u| < pi: the log's branch; the rotation vector 2u is the shortest for |u| <= pi / 2
    assert np.allclose(quaternion_log(quaternion_exp(u)), u, atol=1e-10)
    if np.linalg.norm(u) < np.pi / 2 - 1e-6:
        assert np.allclose(rotation_vector(quaternion_exp(u)), 2 * u, atol=1e-10)


@FUZZ
@given(QUATERNIONS)
def test_matrix_round_trip(q):
    back = from_rotation_matrix(rotation_matrix(q))
    assert same_rotation(back, normalise(q)) > 1 - 1e-12
    scipy_matrix = Rotation.from_quat(to_scipy(q)).as_matrix()
    assert np.abs(rotation_matrix(q) - scipy_matrix).max() < 1e-12


# ---------------------------------------------------------------- the quaternion DMP
def _basis(x, n_basis, alpha):
    """The forcing basis x phi_i(x) / sum phi written out: centers exp(-alpha i/(n-1)),
    widths 1 / (c_{i+1} - c_i)^2 (the last repeated)."""
    centers = np.exp(-alpha * np.linspace(0, 1, n_basis))
    widths = 1.0 / np.diff(centers) ** 2
    widths = np.append(widths, widths[-1])
    phi = np.exp(-widths * (x - centers) ** 2)
    return x * phi / phi.sum()


def integrate_ude(weights, start, goal, times, *, stiffness, damping, alpha):
    """Ude et al.'s equations integrated by scipy (DOP853) on the quaternion's components,
    the error term by scipy's rotations: the independent reference of the rollout."""
    tau = times[-1] - times[0]
    goal_rotation = Rotation.from_quat(to_scipy(goal))

    def rhs(t, state):
        q, eta = state[:4], state[4:]
        current = Rotation.from_quat(to_scipy(q / np.linalg.norm(q)))
        error = (goal_rotation * current.inv()).as_rotvec()
        x = np.exp(-alpha * (t - times[0]) / tau)
        forcing = weights @ _basis(x, weights.shape[1], alpha)
        omega = np.concatenate([[0.0], eta / tau])
        q_rate = 0.5 * _hamilton(omega, q)                       # tau dq/dt = 1/2 eta * q
        return np.concatenate([q_rate, (stiffness * error - damping * eta + forcing) / tau])

    solution = solve_ivp(rhs, (times[0], times[-1]), np.concatenate([start, np.zeros(3)]),
                         t_eval=times, method="DOP853", rtol=1e-12, atol=1e-13)
    q = solution.y[:4].T
    return q / np.linalg.norm(q, axis=1, keepdims=True), solution.y[4:].T / tau


def _hamilton(p, q):
    """p * q written out from i^2 = j^2 = k^2 = ijk = -1 (for the reference only)."""
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def test_rollout_follows_an_independent_integration_on_so3():
    rng = np.random.default_rng(3)
    times = np.linspace(0.0, 1.0, 101)
    weights = rng.normal(scale=60.0, size=(3, 10))
    start = from_scipy(Rotation.from_rotvec([0.3, -0.2, 0.5]))
    goal = from_scipy(Rotation.from_rotvec([-1.0, 1.2, 0.4]))
    reference, omega = integrate_ude(weights, start, goal, times, stiffness=100.0,
                                     damping=20.0, alpha=4.0)
    for substeps, bound in ((1, 5e-6), (2, 3e-7)):
        dmp = QuaternionDMP(n_basis=10, stiffness=100.0, damping=20.0, substeps=substeps)
        q, velocity, _ = dmp.rollout(weights, start, goal, times, derivatives=True)
        error = scipy_angle(q, reference)
        assert error.max() < bound, (substeps, error.max())
        assert np.abs(velocity - omega).max() < 1e3 * bound
    # substeps=2 is the ~1e-7 rad the docs state: well inside 1e-6 rad
    assert error.max() < 1e-6


def test_angular_velocity_and_acceleration_are_the_derivatives_of_the_path():
    rng = np.random.default_rng(5)
    times = np.linspace(0.0, 1.0, 2001)
    dmp = QuaternionDMP(n_basis=8, substeps=1)
    weights = rng.normal(scale=40.0, size=(3, 8))
    start, goal = from_rotation_vector([0.1, 0.2, 0.3]), from_rotation_vector([1.0, -0.5, 0.2])
    q, omega, omega_rate = dmp.rollout(weights, start, goal, times, derivatives=True)
    # q_dot = 1/2 omega * q: omega = 2 vec(q_dot * conj(q)) by central differences
    q_rate = (q[2:] - q[:-2]) / (times[2] - times[0])
    finite = 2 * quaternion_product(q_rate, quaternion_conjugate(q[1:-1]))[:, 1:]
    assert np.abs(finite - omega[1:-1]).max() < 1e-4 * np.abs(omega).max()
    acceleration = (omega[2:] - omega[:-2]) / (times[2] - times[0])
    assert np.abs(acceleration - omega_rate[1:-1]).max() < 1e-4 * np.abs(omega_rate).max()


def _recorded_demos(times, count=4, seed=0):
    """Recorded-looking orientation movements: a minimum-jerk slerp between random
    orientations, times a wobble that vanishes with its rate at both ends, plus a random
    sign on every sample (as a tracker may give)."""
    rng = np.random.default_rng(seed)
    u = (times - times[0]) / (times[-1] - times[0])
    s = u**3 * (10 - 15 * u + 6 * u**2)
    demos = []
    for _ in range(count):
        start = Rotation.random(random_state=rng)
        turn = Rotation.from_rotvec(rng.normal(size=3) * 0.9)
        slerp = Rotation.from_rotvec(np.outer(s, turn.as_rotvec())) * start
        wobble = Rotation.from_rotvec(np.outer(np.sin(np.pi * u) ** 2 * np.sin(3 * np.pi * u),
                                               rng.normal(scale=0.15, size=3)))
        demo = from_scipy(wobble * slerp)
        demos.append(demo * rng.choice([-1.0, 1.0], size=(times.size, 1)))
    return np.stack(demos)


def test_imitation_of_recorded_orientations():
    times = np.linspace(0.0, 2.0, 201)
    demos = _recorded_demos(times)
    dmp = QuaternionDMP(n_basis=25)
    weights = dmp.imitate(times, demos)
    assert weights.shape == (4, 3, 25)
    q = dmp.rollout(weights, demos[:, 0], demos[:, -1], times)
    assert q.shape == (4, 201, 4)
    assert np.abs(np.linalg.norm(q, axis=-1) - 1.0).max() < 1e-12
    error = np.degrees(scipy_angle(q, demos))
    # measured: 0.0012-0.0020 degrees at most along the path with one Gauss-Newton step,
    # 0.007-0.012 with the forcing-term fit alone
    assert error.max() < 0.005, error.max(axis=1)
    assert error[:, -1].max() < 0.5
    forcing_only = QuaternionDMP(n_basis=25, path_iterations=0)
    q0 = forcing_only.rollout(forcing_only.imitate(times, demos), demos[:, 0], demos[:, -1],
                              times)
    assert np.degrees(scipy_angle(q0, demos)).max() < 0.05
    assert np.degrees(scipy_angle(q0, demos)).max() > error.max()
    assert np.allclose(np.degrees(dmp.path_error(weights, times, demos)), error, atol=1e-9)


def test_a_new_goal_is_reached_within_half_a_degree():
    times = np.linspace(0.0, 1.0, 151)
    demos = _recorded_demos(times, count=3, seed=7)
    dmp = QuaternionDMP(n_basis=20)
    weights = dmp.imitate(times, demos)
    rng = np.random.default_rng(8)
    goals = from_scipy(Rotation.from_rotvec(rng.normal(scale=0.4, size=(3, 3)))
                       * Rotation.from_quat(to_scipy(demos[:, -1])))
    q = dmp.rollout(weights, demos[:, 0], goals, times)
    final = np.degrees(scipy_angle(q[:, -1], goals))
    assert final.max() < 0.5, final            # measured 0.07-0.08 degrees
    # arrive: exactly there and at rest, by about the least change of the path
    arrived = dmp.arrive(weights, demos[:, 0], goals, times)
    q_arrived, omega, _ = dmp.rollout(arrived, demos[:, 0], goals, times, derivatives=True)
    assert np.degrees(scipy_angle(q_arrived[:, -1], goals)).max() < 1e-9
    assert np.abs(omega[:, -1]).max() < 1e-9
    assert np.degrees(scipy_angle(q_arrived, q)).max() < 2 * final.max()


def test_rollouts_are_batched_broadcast_and_deterministic():
    rng = np.random.default_rng(9)
    times = np.linspace(0.0, 1.0, 60)
    dmp = QuaternionDMP(n_basis=6)
    weights = rng.normal(scale=30, size=(2, 3, 3, 6))
    start = from_rotation_vector(rng.normal(size=(3, 3)))            # broadcasts over axis 0
    goal = from_rotation_vector([0.2, 0.1, -0.3])
    batch = dmp.rollout(weights, start, goal, times)
    assert batch.shape == (2, 3, 60, 4)
    one = dmp.rollout(weights[1, 2], start[2], goal, times)
    assert np.abs(batch[1, 2] - one).max() < 1e-14
    assert np.array_equal(dmp.rollout(weights, start, goal, times), batch)


def test_goal_scaling_multiplies_the_forcing_term_by_the_start_to_goal_rotation():
    rng = np.random.default_rng(10)
    times = np.linspace(0.0, 1.0, 80)
    weights = rng.normal(scale=5, size=(3, 7))
    start, goal = from_rotation_vector([0.3, 0.0, 0.1]), from_rotation_vector([0.9, -0.6, 0.5])
    scale = (Rotation.from_quat(to_scipy(goal))
             * Rotation.from_quat(to_scipy(start)).inv()).as_rotvec()
    scaled = QuaternionDMP(n_basis=7, goal_scaling=True).rollout(weights, start, goal, times)
    plain = QuaternionDMP(n_basis=7).rollout(weights * scale[:, None], start, goal, times)
    assert np.abs(scaled - plain).max() < 1e-14
    # imitation with the scaling is as good as without
    demos = _recorded_demos(times, count=2, seed=11)
    errors = []
    for goal_scaling in (True, False):
        dmp = QuaternionDMP(n_basis=20, goal_scaling=goal_scaling)
        fitted = dmp.rollout(dmp.imitate(times, demos), demos[:, 0], demos[:, -1], times)
        errors.append(np.degrees(scipy_angle(fitted, demos)).max())
    assert errors[0] < 0.05 and errors[0] < 2 * errors[1], errors


def test_settings_are_parameters_and_are_checked():
    dmp = QuaternionDMP(n_basis=5, stiffness=50.0, path_iterations=0)
    assert dmp.get_params() == {"n_basis": 5, "stiffness": 50.0, "damping": None,
                                "alpha": 4.0, "tau": None, "goal_scaling": False,
                                "substeps": 1, "regularisation": 1e-9, "path_iterations": 0}
    assert repr(type(dmp)(**dmp.get_params())) == repr(dmp)
    assert dmp.resolved_damping == pytest.approx(2 * np.sqrt(50.0))
    dmp.set_params(stiffness=25.0)
    assert dmp.basis_dmp.stiffness == 25.0 and dmp.resolved_damping == 10.0
    with pytest.raises(TdmpError, match="unknown setting.*stifness"):
        dmp.set_params(stifness=3.0)
    with pytest.raises(TypeError):
        QuaternionDMP(n_basis=5, stifness=3.0)
    for bad, match in (({"n_basis": 0}, "QuaternionDMP n_basis: must be > 0"),
                       ({"goal_scaling": 1}, "QuaternionDMP goal_scaling: expected True"),
                       ({"path_iterations": -1}, "QuaternionDMP path_iterations: must be"),
                       ({"stiffness": float("nan")}, "QuaternionDMP stiffness: expected a "
                                                     "finite")):
        with pytest.raises(TdmpError, match=match):
            QuaternionDMP(**bad)
    with pytest.raises(TdmpError, match="CartesianDMP substeps: expected an integer"):
        CartesianDMP(substeps=1.5)
    pose_dmp = CartesianDMP(n_basis=5).set_params(n_basis=8, alpha=3.0)
    assert pose_dmp.position is pose_dmp.orientation.basis_dmp
    assert (pose_dmp.position.n_basis, pose_dmp.orientation.n_basis) == (8, 8)
    assert pose_dmp.position.alpha == pose_dmp.orientation.alpha == 3.0


# ---------------------------------------------------------------- the pose DMP
def test_cartesian_dmp_imitates_poses_with_the_position_dmp_on_the_same_phase():
    times = np.linspace(0.0, 1.0, 121)
    orientations = _recorded_demos(times, count=3, seed=12)
    rng = np.random.default_rng(13)
    u = times**3 * (10 - 15 * times + 6 * times**2)
    positions = np.stack([np.outer(u, rng.normal(size=3)) + np.sin(np.pi * u)[:, None] ** 2
                          * rng.normal(scale=0.1, size=3) for _ in range(3)])
    poses = np.concatenate([positions, orientations], axis=-1)            # (3, T, 7)
    dmp = CartesianDMP(n_basis=20)
    weights = dmp.imitate(times, poses)
    assert weights.shape == (3, 6, 20)
    position_dmp = tdmp.DMP(n_basis=20)
    assert np.abs(weights[:, :3] - position_dmp.imitate(times, positions)).max() < 1e-9
    rolled, velocity, acceleration = dmp.rollout(weights, poses[:, 0], poses[:, -1], times,
                                                 derivatives=True)
    assert rolled.shape == (3, 121, 7) and velocity.shape == acceleration.shape == (3, 121, 6)
    assert np.abs(rolled[..., :3] - positions).max() < 1e-3
    assert np.degrees(scipy_angle(rolled[..., 3:], orientations)).max() < 0.05
    assert np.abs(np.linalg.norm(rolled[..., 3:], axis=-1) - 1).max() < 1e-12
    # arrive: the pose lands on the goal, both parts by their own arrive
    goal = poses[:, -1] + [0.2, -0.1, 0.05, 0, 0, 0, 0]
    goal[:, 3:] = from_scipy(Rotation.from_rotvec([0.3, 0.2, -0.1])
                             * Rotation.from_quat(to_scipy(goal[:, 3:])))
    arrived = dmp.arrive(weights, poses[:, 0], goal, times)
    assert np.array_equal(arrived[:, :3],
                          position_dmp.arrive(weights[:, :3], poses[:, 0, :3], goal[:, :3],
                                              times))
    end = dmp.rollout(arrived, poses[:, 0], goal, times)[:, -1]
    assert np.abs(end[:, :3] - goal[:, :3]).max() < 1e-9
    assert np.degrees(scipy_angle(end[:, 3:], goal[:, 3:])).max() < 1e-9


# ---------------------------------------------------------------- bad inputs
TIMES = np.linspace(0.0, 1.0, 20)


def one_line(exc_info, *fragments):
    message = str(exc_info.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message


def test_bad_quaternions_are_refused_with_where():
    with pytest.raises(TdmpError) as caught:
        normalise([[1.0, 0, 0, 0], [0.0, 0, 0, 0]])
    one_line(caught, "quaternion at index (1,)", "norm 0")
    with pytest.raises(TdmpError) as caught:
        rotation_vector([1.0, 0.0, 0.0])
    one_line(caught, "q: expected shape (..., 4)", "(w, x, y, z)")
    with pytest.raises(TdmpError) as caught:
        orientation_angle([1.0, np.nan, 0, 0], [1.0, 0, 0, 0])
    one_line(caught, "p: contains NaN or infinity at index (1,)")
    with pytest.raises(TdmpError) as caught:
        from_rotation_matrix(np.diag([1.0, 1.0, -1.0]))
    one_line(caught, "matrix: the matrix is no rotation")
    with pytest.raises(TdmpError) as caught:
        sign_continuous([1.0, 0, 0, 0])
    one_line(caught, "sequence along axis -2")


def test_bad_dmp_inputs_are_refused_with_where():
    dmp = QuaternionDMP(n_basis=5)
    demos = np.tile([1.0, 0.0, 0.0, 0.0], (2, 20, 1))
    weights = np.zeros((3, 5))
    cases = [
        (lambda: dmp.imitate(TIMES, demos[..., :3]), "quaternions: expected shape (..., 4)"),
        (lambda: dmp.imitate(TIMES[:10], demos), "has 20 samples per demonstration"),
        (lambda: dmp.imitate(TIMES, np.where(np.arange(20)[:, None] == 7, 0.0, demos)),
         "quaternions: the quaternion at index (0, 7) has norm 0"),
        (lambda: dmp.imitate(TIMES, np.where(np.arange(4) == 2, np.inf, demos)),
         "quaternions: contains NaN or infinity at index (0, 0, 2)"),
        (lambda: dmp.rollout(np.zeros((2, 5)), demos[0, 0], demos[0, 0], TIMES),
         "weights: expected shape (..., 3, 5)"),
        (lambda: dmp.rollout(weights, [0.0, 0, 0, 0], demos[0, 0], TIMES),
         "start: the quaternion has norm 0"),
        (lambda: dmp.rollout(weights, demos[0, 0], [1.0, 0, 0], TIMES),
         "goal: expected shape (..., 4)"),
        (lambda: dmp.rollout(np.zeros((4, 3, 5)), np.tile(demos[0, 0], (3, 1)), demos[0, 0],
                             TIMES), "do not broadcast"),
        (lambda: dmp.rollout(weights, demos[0, 0], demos[0, 0], TIMES[::-1]),
         "times: must be strictly increasing"),
        (lambda: dmp.arrive(weights, demos[0, 0], demos[0, 0], TIMES, iterations=0),
         "arrive iterations: must be > 0"),
        (lambda: QuaternionDMP(n_basis=5, goal_scaling=True).imitate(TIMES, demos),
         "demonstration 0 has no rotation from start to goal about axis x"),
    ]
    for call, fragment in cases:
        with pytest.raises(TdmpError) as caught:
            call()
        one_line(caught, fragment)
    pose_dmp = CartesianDMP(n_basis=5)
    poses = np.concatenate([np.zeros((20, 3)), demos[0]], axis=1)
    for call, fragment in [
        (lambda: pose_dmp.imitate(TIMES, poses[:, :6]), "poses: expected shape (..., 7)"),
        (lambda: pose_dmp.imitate(TIMES, np.where(np.arange(7) >= 3, 0.0, poses)),
         "poses (quaternion part, entries 3-6): the quaternion at index (0,) has norm 0"),
        (lambda: pose_dmp.rollout(np.zeros((3, 5)), poses[0], poses[-1], TIMES),
         "weights: expected shape (..., 6, 5)"),
        (lambda: pose_dmp.rollout(np.zeros((6, 5)), poses[0, :4], poses[-1], TIMES),
         "start: expected shape (..., 7)"),
        (lambda: pose_dmp.rollout(np.full((6, 5), np.nan), poses[0], poses[-1], TIMES),
         "weights: contains NaN or infinity at index (0, 0)"),
    ]:
        with pytest.raises(TdmpError) as caught:
            call()
        one_line(caught, fragment)


def test_arrival_without_the_fast_stage_takes_the_exact_steps(monkeypatch):
    """The exact forward-difference steps (what the fast correction hands over when it does
    not converge) also land on the goal at rest, on about the same path."""
    import tdmp.pose.quaternion_dmp as module

    times = np.linspace(0.0, 1.0, 81)
    demos = _recorded_demos(times, count=2, seed=11)
    dmp = QuaternionDMP(n_basis=12)
    weights = dmp.imitate(times, demos)
    rng = np.random.default_rng(12)
    goals = from_scipy(Rotation.from_rotvec(rng.normal(scale=0.4, size=(2, 3)))
                       * Rotation.from_quat(to_scipy(demos[:, -1])))
    fast = dmp.arrive(weights, demos[:, 0], goals, times)
    monkeypatch.setattr(module, "FAST_ARRIVAL_STEPS", 0)
    exact = dmp.arrive(weights, demos[:, 0], goals, times)
    for arrived in (fast, exact):
        q, omega, _ = dmp.rollout(arrived, demos[:, 0], goals, times, derivatives=True)
        assert np.degrees(scipy_angle(q[:, -1], goals)).max() < 1e-9
        assert np.abs(omega[:, -1]).max() < 1e-9
    q_fast = dmp.rollout(fast, demos[:, 0], goals, times)
    q_exact = dmp.rollout(exact, demos[:, 0], goals, times)
    assert np.degrees(scipy_angle(q_fast, q_exact)).max() < 0.01


@pytest.mark.parametrize("tiny", [3.8258608e-159, 2.22507386e-311])
def test_log_near_the_antipode_keeps_its_angle_when_the_vector_part_underflows(tiny):
    """Found by hypothesis: near w = -1 a vector part whose squares underflow into
    subnormals gave the angle pi + 2.4e-7 (and overflowed for 1e-311)."""
    q = np.array([-1.0, tiny, tiny, tiny])
    u = quaternion_log(q)
    assert abs(np.linalg.norm(u) - np.pi) < 1e-15
    assert np.allclose(u, np.pi / np.sqrt(3.0), atol=1e-15)
    assert np.allclose(quaternion_exp(u), normalise(q), atol=1e-12)
