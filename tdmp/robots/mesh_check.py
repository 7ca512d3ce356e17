"""Independent verification: exact distances between a robot's collision meshes and the
obstacles, by Pinocchio and coal (the ``tdmp[robots]`` extra).

Nothing here is used by the solvers: it reads the URDF with Pinocchio, loads the meshes with
coal and measures the signed distance of every collision geometry (the Panda's 17) to every
obstacle along the movements, so a check of tdmp's sphere model does not rely on tdmp's own
URDF reader, mesh reader or kinematics.
"""

from __future__ import annotations

import numpy as np

from ..geometry.shapes import Box, Capsule, Sphere
from ..util.validation import TdmpError, as_float_array

__all__ = ["MeshClearance", "coal_placement", "mesh_report"]


def coal_placement(obstacle, coal=None):
    """A 3-D obstacle as coal sees it: ``(shape, rotation, translation)``.

    A capsule is coal's along its own z axis, rotated onto the segment (Rodrigues' formula
    for the rotation taking z to the segment's direction).

    Raises
    ------
    TdmpError
        For an obstacle that is not 3-D (coal's shapes live in space).
    """
    if coal is None:
        import coal
    if isinstance(obstacle, Sphere):
        return coal.Sphere(obstacle.radius), np.eye(3), np.asarray(obstacle.center, float)
    if isinstance(obstacle, Box) and obstacle.dim == 3:
        rotation = np.eye(3) if obstacle.rotation_axes is None else np.array(obstacle.rotation_axes)
        return (coal.Box(*(2.0 * np.asarray(obstacle.half_extents))), rotation,
                np.asarray(obstacle.center, float))
    if isinstance(obstacle, Capsule) and obstacle.dim == 3:
        start, end = np.asarray(obstacle.start), np.asarray(obstacle.end)
        length = float(np.linalg.norm(end - start))
        return (coal.Capsule(obstacle.radius, length), _rotation_onto(
            (end - start) / length), 0.5 * (start + end))
    raise TdmpError(f"mesh check: a {type(obstacle).__name__} of dimension "
                    f"{getattr(obstacle, 'dim', '?')} is not a 3-D obstacle")


def _rotation_onto(axis: np.ndarray) -> np.ndarray:
    """A rotation taking the z axis to the unit vector ``axis``."""
    cross = np.cross([0.0, 0.0, 1.0], axis)
    sine, cosine = float(np.linalg.norm(cross)), float(axis[2])
    if sine < 1e-12:
        return np.eye(3) if cosine > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0.0, -cross[2], cross[1]], [cross[2], 0.0, -cross[0]],
                  [-cross[1], cross[0], 0.0]])
    return np.eye(3) + k + k @ k * ((1.0 - cosine) / sine**2)


class MeshClearance:
    """Exact whole-robot clearance of obstacles, from the URDF's collision meshes.

    Parameters
    ----------
    urdf : path
    package_dirs : sequence of paths
        Where ``package://`` mesh names are found.
    joint_names : sequence of str
        The order of the joints in the trajectories to check (a :class:`tdmp.SerialArm`'s
        ``joint_names``); every other joint stays at ``frozen`` or 0.
    obstacles : list of tdmp.Sphere, tdmp.Box or tdmp.Capsule (3-D)
    frozen : dict, optional
        Values of the joints not in ``joint_names``.
    """

    def __init__(self, urdf, package_dirs, joint_names, obstacles, frozen=None):
        try:
            import coal
            import pinocchio as pin
        except ImportError:
            raise TdmpError("the mesh check needs Pinocchio and coal: "
                            "pip install \"tdmp[robots]\"") from None
        self._pin, self._coal = pin, coal
        from pathlib import Path

        dirs = [str(d) for d in ([package_dirs] if isinstance(package_dirs, (str, Path))
                                 else package_dirs)]
        if isinstance(obstacles, (str, bytes)) or not hasattr(obstacles, "__iter__"):
            raise TdmpError(f"mesh check: obstacles: expected a list, got "
                            f"{type(obstacles).__name__}")
        try:
            self.model, self.collision, _ = pin.buildModelsFromUrdf(str(urdf), dirs)
        except (ValueError, RuntimeError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise TdmpError(f"mesh check: Pinocchio cannot read {urdf}: {first}") from None
        self.robot_geometries = len(self.collision.geometryObjects)
        for i, obstacle in enumerate(obstacles):
            try:
                shape, rotation, translation = coal_placement(obstacle, coal)
            except TdmpError:
                raise TdmpError(f"mesh check: obstacle {i} is a {type(obstacle).__name__}; "
                                f"expected a 3-D tdmp.Sphere, Box or Capsule") from None
            placement = pin.SE3(rotation, translation)
            index = self.collision.addGeometryObject(
                pin.GeometryObject(f"obstacle_{i}", 0, 0, placement, shape))
            for robot in range(self.robot_geometries):
                self.collision.addCollisionPair(pin.CollisionPair(robot, index))
        self.n_obstacles = len(obstacles)
        self.data = self.model.createData()
        self.collision_data = self.collision.createData()
        self.neutral = pin.neutral(self.model)
        for name, value in (frozen or {}).items():
            value = as_float_array(value, f"mesh check frozen[{name!r}]", shape=())
            self.neutral[self._q_index(name)] = float(value)
        self.indices = np.array([self._q_index(name) for name in joint_names])
        self.pair_links = [self.model.frames[self.collision.geometryObjects[
            pair.first].parentFrame].name for pair in self.collision.collisionPairs]

    def _q_index(self, name: str) -> int:
        if not self.model.existJointName(name):
            raise TdmpError(f"mesh check: the URDF has no joint {name!r}")
        return int(self.model.idx_qs[self.model.getJointId(name)])

    def distances(self, trajectories) -> np.ndarray:
        """Smallest signed distance between any collision geometry and any obstacle, per
        sample: shape (..., T) of trajectories (..., T, n)."""
        pin = self._pin
        trajectories = as_float_array(trajectories, "trajectories")
        if trajectories.ndim < 1 or trajectories.shape[-1] != len(self.indices):
            raise TdmpError(f"mesh check: trajectories have {trajectories.shape[-1]} joints, "
                            f"expected {len(self.indices)}")
        flat = trajectories.reshape(-1, len(self.indices))
        out = np.full(len(flat), np.inf)
        if not self.n_obstacles:
            return out.reshape(trajectories.shape[:-1])
        q = self.neutral.copy()
        for k, config in enumerate(flat):
            q[self.indices] = config
            pin.computeDistances(self.model, self.data, self.collision, self.collision_data, q)
            out[k] = min(result.min_distance for result in self.collision_data.distanceResults)
        return out.reshape(trajectories.shape[:-1])


def mesh_report(task, trajectories, queries=None) -> dict:
    """The exact mesh distance along every movement next to the sphere model's.

    Parameters
    ----------
    task : tdmp.Task
        With a :class:`tdmp.SerialArm` from :func:`tdmp.robots.panda` (or any arm whose
        URDF is example-robot-data's) and constant obstacles.
    trajectories : array_like, shape (n, T, n_joints)
        Joint trajectories, joints in the arm's order.

    Returns
    -------
    dict
        ``mesh`` and ``spheres``, (n,) smallest distance per movement by the meshes and by
        the sphere model; ``limit_margin`` (n,) radians inside the joint limits; ``clear``
        (n,) bool, the mesh distance at or above the clearance and the limits kept.
    """
    from .serial_arm import SerialArm

    # A tdmp.Task by what it offers (the problem layer sits above the robots).
    if not isinstance(getattr(task, "task_space", None), SerialArm) or not all(
            hasattr(task, name) for name in ("obstacles", "min_clearance", "limit_margin")):
        raise TdmpError("mesh_report: expected a tdmp.Task whose task_space is a "
                        "tdmp.SerialArm read from a URDF")
    if callable(task.obstacles):
        raise TdmpError("mesh_report: the obstacles must not depend on the query")
    arm = task.task_space
    if arm.urdf is None:
        raise TdmpError("mesh_report: the arm was not read from a URDF")
    trajectories = as_float_array(trajectories, "trajectories", ndim=3)
    queries = np.zeros((len(trajectories), task.query_dim)) if queries is None else queries
    checker = MeshClearance(arm.urdf, arm.package_dirs, arm.joint_names, task.obstacles,
                            frozen=arm.frozen)
    mesh = checker.distances(trajectories).min(axis=1)
    spheres = task.min_clearance(queries, trajectories)
    margin = task.limit_margin(trajectories).min(axis=1)
    return {"mesh": mesh, "spheres": spheres, "limit_margin": margin,
            "clear": (mesh >= task.clearance) & (margin >= 0)}
