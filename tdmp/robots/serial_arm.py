"""A serial kinematic chain read from a URDF, with a conservative sphere model of its links.

Forward kinematics is written once (:meth:`SerialArm._frames`, on the algebra of
:mod:`.chain_algebra`): rotations and translations as
3 x 3 and 3 lists of entries that are either Python floats (the URDF's constant transforms) or
arrays / CasADi expressions, composed with products that skip the constant zeros and ones.
The same code serves numpy, batched over any leading axes, and CasADi, on columns of a
trajectory. The Jacobian is the geometric one (numpy); tests pin both to Pinocchio.

The collision model is a set of spheres per link, in the link's frame.
:func:`.spheres.fit_link_spheres` builds it from the link's collision geometry (STL meshes and
boxes, read by :mod:`.urdf`) so that every triangle of the geometry lies inside one sphere: the
union of the spheres contains the link, so a sphere clear of an obstacle by ``c`` means the
link is too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry.quaternion import (
    as_quaternions,
    from_rotation_matrix,
)
from ..util.validation import (
    TdmpError,
    as_float_array,
    format_point,
)
from .arm_clearance import CHUNK, arm_clearance
from .chain_algebra import (
    add,
    apply,
    axis_rotation,
    is_constant,
    matmul,
    multiply,
)
from .inverse_kinematics import solve_inverse
from .joints import joint_angles
from .swept import sphere_lever_arms
from .urdf_arm import read_arm

__all__ = ["InverseKinematicsGoal", "SerialArm"]


@dataclass(frozen=True, eq=False)
class SerialArm:
    """A kinematic chain: joints from a base link to a tip link, and collision spheres.

    Build one with :meth:`from_urdf`. The DMP runs in the arm's joint space (the joints in
    the chain's order, base to tip); :meth:`forward` is the tip's position, the task-space
    path; obstacles are measured against every collision sphere.

    Attributes
    ----------
    joint_names : tuple of str
    lower, upper : ndarray, shape (n,)
        Joint limits from the URDF (+-inf for continuous joints).
    chain_steps : tuple
        Per chain joint from the base: its constant rotation and translation (3 x 3 and 3
        lists of floats, :mod:`tdmp.robots.chain_algebra`) and the joint, or None where it
        is fixed.
    sphere_frames : tuple of int
        The chain frame each collision sphere is fixed in.
    sphere_links : tuple of str
        The link of each collision sphere.
    sphere_centers : ndarray, shape (S, 3)
        In the frame of their link's nearest chain frame.
    sphere_radii : ndarray, shape (S,)
    home : ndarray, shape (n,)
        A reference configuration (the start of inverse kinematics by default).
    """

    name: str
    joint_names: tuple[str, ...]
    base_link: str
    tip_link: str
    chain_steps: tuple = field(repr=False)
    sphere_frames: tuple[int, ...] = field(repr=False)
    sphere_links: tuple[str, ...] = field(repr=False)
    sphere_centers: np.ndarray = field(repr=False)
    sphere_radii: np.ndarray = field(repr=False)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    home: np.ndarray = field(repr=False)
    #: Where the arm was read from (for the mesh check, :mod:`tdmp.robots.mesh_check`).
    urdf: Path | None = field(default=None, repr=False)
    package_dirs: tuple = field(default=(), repr=False)
    frozen: dict = field(default_factory=dict, repr=False)
    #: Sharpness (1/m) of the smooth minimum over spheres that the solvers constrain
    #: (:mod:`tdmp.problem.constraints`): below the spheres' smallest distance by at most
    #: log(S) / 300 (1 cm for the Panda's 20 spheres), about 2 mm where two spheres are
    #: equally near.
    softmin_sharpness: float = 300.0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path, base_link: str, tip_link: str, *, package_dirs=(),
                  frozen: dict | None = None, home=None, sphere_width: float = 0.0,
                  max_spheres: int | None = None,
                  spheres_per_link: dict | None = None) -> SerialArm:
        """Read the chain from ``base_link`` to ``tip_link`` and fit its sphere model.

        Parameters
        ----------
        path : str or Path
            The URDF.
        base_link, tip_link : str
        package_dirs : sequence of paths
            Where ``package://`` mesh names are looked up.
        frozen : dict, optional
            Joint name -> fixed value for movable joints off the chain (grippers). Links
            that hang off the chain through fixed or frozen joints join their chain link's
            collision model. Default: 0 (clipped into the joint's limits).
        home : array_like, optional
            Reference configuration (default: the middle of the limits, 0 for continuous
            joints).
        sphere_width : float
            Smallest sphere diameter considered when choosing how many spheres a link gets.
        max_spheres : int, optional
            Cap on spheres per link (default 8).
        spheres_per_link : dict, optional
            Link name -> its number of spheres, overriding the rule and the cap.
        """
        return cls(**read_arm(path, base_link, tip_link, package_dirs=package_dirs,
                              frozen=frozen, home=home, sphere_width=sphere_width,
                              max_spheres=max_spheres, spheres_per_link=spheres_per_link))

    def __getstate__(self):
        # The cached CasADi functions are rebuilt on demand, not pickled.
        return {k: v for k, v in self.__dict__.items()
                if k not in ("_tip_cache", "_pose_cache")}

    def __setstate__(self, state):
        self.__dict__.update(state)

    # ------------------------------------------------------------------ sizes
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def workspace_dim(self) -> int:
        return 3

    @property
    def n_spheres(self) -> int:
        return len(self.sphere_radii)

    def lever_arms(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on every sphere center's motion per joint, over all configurations
        (:mod:`tdmp.robots.swept`): shapes (S, n).

        ``first[s, j]`` bounds ``|d c_s / d q_j|``: for a revolute joint the distance of the
        center from the joint's axis, at most the chain's constant offsets from the joint to
        the sphere's frame (prismatic travel in between at its largest) plus the center's
        offset in that frame; 1 for a prismatic joint. ``second[s, j]`` is the lever r_j of
        the curvature bound ``|d^2 c_s / d q_i d q_j| <= 2 r_max(i, j)``: the same
        distance for a revolute joint, 1/2 for a prismatic one; 0 where joint j does not
        move the sphere."""
        found = self.__dict__.get("_lever_arms")
        if found is None:
            found = sphere_lever_arms(self)
            self.__dict__["_lever_arms"] = found   # frozen: cached by hand
        return found[0].copy(), found[1].copy()

    # ------------------------------------------------------------------ kinematics
    def _frames(self, joints, cos, sin) -> list[tuple[list, list]]:
        """Rotation and position of every chain frame (base first) from per-joint values
        (arrays or expressions); entries may be Python floats."""
        rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        position = [0.0, 0.0, 0.0]
        frames = [(rotation, position)]
        index = 0
        for constant_r, constant_p, joint in self.chain_steps:
            position = [add(a, b) for a, b in zip(apply(rotation, constant_p), position)]
            rotation = matmul(rotation, constant_r)
            if joint is not None:
                value = joints[index]
                index += 1
                if joint.kind == "prismatic":
                    offset = [multiply(float(a), value) for a in joint.axis]
                    position = [add(a, b) for a, b in zip(apply(rotation, offset), position)]
                else:
                    rotation = matmul(rotation, axis_rotation(joint.axis, cos(value),
                                                                sin(value)))
            frames.append((rotation, position))
        return frames

    def _sphere_points(self, frames, members=None) -> list[list]:
        points = []
        members = range(self.n_spheres) if members is None else members
        for s in members:
            frame, center = self.sphere_frames[s], self.sphere_centers[s]
            rotation, position = frames[frame]
            local = [float(v) for v in center]
            points.append([add(a, b) for a, b in zip(apply(rotation, local), position)])
        return points

    def joint_array(self, q) -> np.ndarray:
        """Joint angles ``q`` as a float array (..., n_joints), checked: one line naming the
        shape otherwise."""
        return joint_angles(q, self.n_joints)

    @staticmethod
    def _stack(entries, shape) -> np.ndarray:
        return np.stack([np.broadcast_to(np.asarray(e, dtype=float), shape) for e in entries],
                        axis=-1)

    def forward(self, q) -> np.ndarray:
        """Tip positions for joint values ``q`` of shape (..., n_joints): (..., 3)."""
        q = self.joint_array(q)
        frames = self._frames(np.moveaxis(q, -1, 0), np.cos, np.sin)
        return self._stack(frames[-1][1], q.shape[:-1])

    def frames(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (..., F, 3, 3) and positions (..., F, 3) of the chain frames."""
        q = self.joint_array(q)
        frames = self._frames(np.moveaxis(q, -1, 0), np.cos, np.sin)
        shape = q.shape[:-1]
        rotations = np.stack([np.stack([self._stack(row, shape) for row in r], axis=-2)
                              for r, _ in frames], axis=-3)
        positions = np.stack([self._stack(p, shape) for _, p in frames], axis=-2)
        return rotations, positions

    def sphere_positions(self, q) -> np.ndarray:
        """World centers of the collision spheres: (..., S, 3)."""
        q = self.joint_array(q)
        flat = q.reshape(-1, self.n_joints)
        out = np.empty((len(flat), self.n_spheres, 3))
        for start in range(0, len(flat), CHUNK):
            coords = self.sphere_coordinates(flat[start:start + CHUNK])
            out[start:start + CHUNK] = np.stack(coords, axis=-1).swapaxes(0, 1)
        return out.reshape(q.shape[:-1] + (self.n_spheres, 3))

    def clearance(self, q, obstacles) -> np.ndarray:
        """Signed distance of the whole arm (every sphere) to the nearest obstacle, per
        configuration: shape ``q.shape[:-1]`` (+inf without obstacles;
        :func:`tdmp.robots.arm_clearance.arm_clearance`). 10,000 movements of 200 samples:
        docs/benchmarks-history.md."""
        return arm_clearance(self, q, obstacles)

    def sphere_coordinates(self, q: np.ndarray, members=None) -> list[np.ndarray]:
        """x, y and z of every sphere center, each (S, m), for configurations (m, n).

        Elementwise, with the URDF's constants folded in, on chunks small enough for the
        cache (``CHUNK``): on millions of configurations at once the same code was
        memory-bound, and stacked rotations times the spheres by matrix products were
        slower than this (the products are 3 x 3)."""
        frames = self._frames(list(q.T), np.cos, np.sin)
        members = range(self.n_spheres) if members is None else members
        coords = [np.empty((len(members), len(q))) for _ in range(3)]
        for row, point in enumerate(self._sphere_points(frames, members)):
            for i in range(3):
                coords[i][row] = point[i]
        return coords

    def forward_casadi(self, q):
        """Tip (x, y, z) of a CasADi matrix ``q`` of shape (T, n_joints), as columns."""
        import casadi as ca

        frames = self._frames(self._columns(q), ca.cos, ca.sin)
        return tuple(self._expression(v, q) for v in frames[-1][1])

    def sphere_positions_casadi(self, q) -> list[tuple]:
        """Sphere centers of a CasADi matrix ``q`` (T, n_joints): per sphere, (x, y, z)."""
        import casadi as ca

        frames = self._frames(self._columns(q), ca.cos, ca.sin)
        return [tuple(self._expression(v, q) for v in point)
                for point in self._sphere_points(frames)]

    def _columns(self, q):
        if len(getattr(q, "shape", ())) != 2 or q.shape[1] != self.n_joints:
            raise TdmpError(f"joint angles: expected {self.n_joints} columns, got {q.shape}")
        return [q[:, k] for k in range(self.n_joints)]

    @staticmethod
    def _expression(value, q):
        import casadi as ca

        return ca.DM.ones(q.shape[0], 1) * value if is_constant(value) else value

    def _axes_and_origins(self, q):
        """World axis (..., n, 3) and origin (..., n, 3) of every movable joint."""
        rotations, positions = self.frames(q)
        axes, origins, frame = [], [], 0
        for _, _, joint in self.chain_steps:
            frame += 1
            if joint is None:
                continue
            # The joint's motion leaves its axis fixed in the child frame, and its origin.
            axes.append(rotations[..., frame, :, :] @ joint.axis)
            origins.append(positions[..., frame, :])
        return np.stack(axes, axis=-2), np.stack(origins, axis=-2), rotations, positions

    def movable_before(self) -> np.ndarray:
        """(F, n) mask: movable joint j moves chain frame f."""
        mask, count = [np.zeros(self.n_joints, bool)], 0
        for _, _, joint in self.chain_steps:
            row = mask[-1].copy()
            if joint is not None:
                row[count] = True
                count += 1
            mask.append(row)
        return np.array(mask)

    def _point_jacobian(self, points, frames_of_points, axes, origins) -> np.ndarray:
        """d(points)/dq for points (..., P, 3) fixed in chain frames: (..., P, 3, n)."""
        kinds = np.array([j.kind == "prismatic" for *_, j in self.chain_steps if j is not None])
        arm = points[..., :, None, :] - origins[..., None, :, :]          # (..., P, n, 3)
        columns = np.cross(np.broadcast_to(axes[..., None, :, :], arm.shape), arm)
        columns = np.where(kinds[:, None], np.broadcast_to(axes[..., None, :, :], arm.shape),
                           columns)
        mask = self.movable_before()[np.asarray(frames_of_points, dtype=int)]  # (P, n)
        return np.swapaxes(columns * mask[..., None], -1, -2)

    def jacobian(self, q) -> np.ndarray:
        """d(tip)/dq: shape (..., 3, n_joints)."""
        q = self.joint_array(q)
        axes, origins, _, positions = self._axes_and_origins(q)
        tip = positions[..., -1:, :]
        return self._point_jacobian(tip, [len(self.chain_steps)], axes, origins)[..., 0, :, :]

    def tip_orientation(self, q) -> np.ndarray:
        """Orientation of the tip link's frame: unit quaternions (w, x, y, z), (..., 4)."""
        rotations, _ = self.frames(q)
        return from_rotation_matrix(rotations[..., -1, :, :])

    def angular_jacobian(self, q) -> np.ndarray:
        """The tip frame's angular velocity per joint velocity, in the base frame: shape
        (..., 3, n_joints) (a revolute joint's world axis, zero for a prismatic one)."""
        q = self.joint_array(q)
        axes = self._axes_and_origins(q)[0]
        kinds = np.array([j.kind == "prismatic" for *_, j in self.chain_steps if j is not None])
        return np.swapaxes(np.where(kinds[:, None], 0.0, axes), -1, -2)

    def sphere_jacobian(self, q) -> np.ndarray:
        """d(sphere centers)/dq: shape (..., S, 3, n_joints)."""
        q = self.joint_array(q)
        axes, origins, rotations, positions = self._axes_and_origins(q)
        # The centers from the same frames (not a second pass of the kinematics).
        frames = np.asarray(self.sphere_frames, dtype=int)
        centers = (np.einsum("...sij,sj->...si", rotations[..., frames, :, :],
                             self.sphere_centers) + positions[..., frames, :])
        return self._point_jacobian(centers, self.sphere_frames, axes, origins)

    # ----------------------------------- the task-space interface (tdmp.problem.constraints)
    @property
    def collision_radii(self) -> np.ndarray:
        return self.sphere_radii

    def collision_points(self, q) -> np.ndarray:
        """(..., S, 3): the sphere centers."""
        return self.sphere_positions(q)

    def collision_jacobian(self, q) -> np.ndarray:
        """(..., S, 3, n_joints)."""
        return self.sphere_jacobian(q)

    def collision_points_casadi(self, q) -> list[tuple]:
        return self.sphere_positions_casadi(q)

    # ------------------------------------------------------------------ inverse
    def tip_function(self):
        """CasADi function q (n_joints,) -> the tip (3,), built once per arm: called on an
        NLP's MX symbols it is one node, whose derivatives CasADi takes from this SX
        function, instead of the whole kinematic chain written out in MX."""
        cached = self.__dict__.get("_tip_only_cache")
        if cached is None:
            import casadi as ca

            q = ca.SX.sym("q", 1, self.n_joints)
            cached = ca.Function("tip_position", [q.T], [ca.vertcat(*self.forward_casadi(q))])
            object.__setattr__(self, "_tip_only_cache", cached)
        return cached

    def tip_and_jacobian_function(self):
        """CasADi function q (n,) -> (tip (3,), d tip / dq (3, n)), built once per arm: the
        iterations of inverse kinematics on one or a few targets are dominated by Python's
        overhead in the numpy kinematics, which this function does not have."""
        cached = self.__dict__.get("_tip_cache")
        if cached is None:
            import casadi as ca

            q = ca.SX.sym("q", 1, self.n_joints)
            tip = ca.vertcat(*self.forward_casadi(q))
            cached = ca.Function("tip", [q.T], [tip, ca.jacobian(tip, q)])
            object.__setattr__(self, "_tip_cache", cached)
        return cached

    def pose_function(self):
        """CasADi function q (n,) -> (tip (3,), R (9,) row-major, d tip / dq (3, n),
        d R / dq (9, n)), built once per arm, for the inverse kinematics of poses (as
        :meth:`tip_and_jacobian_function` is for positions)."""
        cached = self.__dict__.get("_pose_cache")
        if cached is None:
            import casadi as ca

            q = ca.SX.sym("q", 1, self.n_joints)
            rotation, position = self._frames(self._columns(q), ca.cos, ca.sin)[-1]
            tip = ca.vertcat(*(self._expression(v, q) for v in position))
            flat = ca.vertcat(*(self._expression(v, q) for row in rotation for v in row))
            cached = ca.Function("pose", [q.T], [tip, flat, ca.jacobian(tip, q),
                                                 ca.jacobian(flat, q)])
            object.__setattr__(self, "_pose_cache", cached)
        return cached

    def inverse(self, points, *, orientations=None, initial=None, tolerance: float = 1e-9,
                max_iterations: int = 200) -> np.ndarray:
        """Joint values within the limits that put the tip at ``points`` (shape (..., 3)),
        and with ``orientations`` its frame at those orientations too (a pose).

        Gauss-Newton from ``initial`` (default :attr:`home`, clipped into the limits), each
        step projected into the joint limits; the redundancy is resolved by staying near ``initial``
        (a null-space pull), so neighbouring targets get neighbouring configurations.

        Parameters
        ----------
        points : array_like, shape (..., 3)
        orientations : array_like, shape (..., 4), optional
            Unit quaternions (w, x, y, z) of the tip link's frame (:meth:`tip_orientation`).
            The error is then the 6-vector of the position's and the rotation vector's
            (radians) from the tip's pose to the target's, and ``tolerance`` bounds both.
        initial : array_like, shape (n_joints,) or (..., n_joints), optional
        tolerance : float
        max_iterations : int

        Raises
        ------
        TdmpError
            If some point is not reached within ``tolerance`` (out of reach, or blocked by
            the limits).
        """
        return solve_inverse(self, points, orientations=orientations, initial=initial,
                             tolerance=tolerance, max_iterations=max_iterations)


class _ConstantPoint:
    """A target that does not depend on the query (picklable, unlike a lambda)."""

    def __init__(self, point: np.ndarray):
        self.point = point

    def __call__(self, q) -> np.ndarray:
        return self.point


class InverseKinematicsGoal:
    """A task's joint-space goal from a task-space target: ``q -> arm.inverse(target(q))``.

    Use it as ``tdmp.Task(goal=InverseKinematicsGoal(arm, target), ...)``. Each query's
    solution is kept: the fit and its verification ask for the goals of the same thousands of
    queries again and again, and one solve takes milliseconds. Picklable when ``target`` is
    (a module-level function).

    Parameters
    ----------
    arm : SerialArm
    target : callable or array_like
        ``target(q)`` -> the tip's 3-D position at query ``q``, or a constant position.
    initial : array_like, optional
        Where every solve starts (default ``arm.home``): the same start for every query, so
        neighbouring targets get neighbouring configurations.
    orientation : callable or array_like, optional
        The tip frame's orientation at the goal, a unit quaternion (w, x, y, z), as a
        function of the query or a constant: the goal is then a pose (position and
        orientation), reached through :meth:`SerialArm.inverse` with ``orientations``.
    """

    def __init__(self, arm: SerialArm, target, initial=None, orientation=None):
        if not isinstance(arm, SerialArm):
            raise TdmpError(f"InverseKinematicsGoal: expected a tdmp.SerialArm, got "
                            f"{type(arm).__name__}")
        if not callable(target):
            point = as_float_array(target, "InverseKinematicsGoal target", shape=(3,))
            target = _ConstantPoint(point)
        if orientation is not None and not callable(orientation):
            orientation = as_quaternions(orientation, "InverseKinematicsGoal orientation",
                                         ndim=1)
        self.arm, self.target, self.orientation = arm, target, orientation
        self.initial = arm.home if initial is None else arm.joint_array(initial)
        self._solved: dict[tuple, np.ndarray] = {}

    def solve_many(self, queries) -> np.ndarray:
        """The goals of many queries (n, k) at once (a 2-D array: one query a row): shape
        (n, n_joints), every query not
        solved before in one batch of :meth:`SerialArm.inverse` (each point's iterations are
        its own, so a goal is the same solved alone or in a batch). Where the batch fails
        (a target out of reach), query by query, so that the message names the query."""
        from ..util.validation import call_user_function

        queries = as_float_array(queries, "InverseKinematicsGoal.solve_many queries", ndim=2)
        if not len(queries):
            return np.zeros((0, self.arm.n_joints))
        keys = [tuple(float(v) for v in np.ravel(q)) for q in queries]
        new = [key for key in dict.fromkeys(keys) if key not in self._solved]
        if new:
            points = np.stack([as_float_array(call_user_function(
                self.target, np.array(key), "InverseKinematicsGoal target"),
                "InverseKinematicsGoal target", shape=(3,)) for key in new])
            orientations = self.orientation
            if callable(orientations):
                orientations = np.stack([as_quaternions(call_user_function(
                    orientations, np.array(key), "InverseKinematicsGoal orientation"),
                    "InverseKinematicsGoal orientation", ndim=1) for key in new])
            elif orientations is not None:
                orientations = np.broadcast_to(orientations, (len(new), 4))
            try:
                solved = self.arm.inverse(points, orientations=orientations,
                                          initial=self.initial)
            except TdmpError:
                for key in new:
                    try:
                        self(np.array(key))
                    except TdmpError as exc:
                        raise TdmpError(f"InverseKinematicsGoal at query "
                                        f"{format_point(key)}: {exc}") from None
            self._solved.update(zip(new, solved))
        return np.stack([self._solved[key].copy() for key in keys])

    def __call__(self, q) -> np.ndarray:
        key = tuple(float(v) for v in np.ravel(q))
        if key not in self._solved:
            from ..util.validation import call_user_function

            q = np.asarray(q, dtype=float)
            point = call_user_function(self.target, q, "InverseKinematicsGoal target")
            orientation = self.orientation
            if callable(orientation):
                orientation = as_quaternions(
                    call_user_function(orientation, q, "InverseKinematicsGoal orientation"),
                    "InverseKinematicsGoal orientation", ndim=1)
            self._solved[key] = self.arm.inverse(point, orientations=orientation,
                                                 initial=self.initial)
        return self._solved[key].copy()
