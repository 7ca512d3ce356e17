"""Task spaces that move: arms and their kinematics, numpy and CasADi.

:mod:`.planar_arm` (:class:`PlanarArm`, the paper's two-link arm), :mod:`.serial_arm`
(:class:`SerialArm` from a URDF, with a sphere model of its collision meshes) with
:mod:`.chain_algebra` (its kinematics' algebra), :mod:`.urdf_arm` (reading it from a URDF),
:mod:`.inverse_kinematics`, :mod:`.arm_clearance` (the whole arm's distance to obstacles) and
:mod:`.swept` (between two configurations), :mod:`.joints` (joint angles, checked),
:mod:`.urdf` (reading a URDF and its meshes), :mod:`.spheres` (the conservative sphere model),
:mod:`.panda` (the Franka Panda from example-robot-data: :func:`panda`) and
:mod:`.mesh_check` (the exact mesh distance by Pinocchio and coal, the independent check).
"""

from .panda import PANDA_HOME, panda, panda_urdf, robot_data_dir

__all__ = ["PANDA_HOME", "panda", "panda_urdf", "robot_data_dir"]
