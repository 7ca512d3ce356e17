"""Task spaces that move: arms and their kinematics, numpy and CasADi.

:mod:`.planar_arm` (:class:`PlanarArm`, the paper's two-link arm), :mod:`.serial_arm`
(:class:`SerialArm` from a URDF, with a sphere model of its collision meshes), :mod:`.urdf`
(reading a URDF and its meshes), :mod:`.spheres` (the conservative sphere model),
:mod:`.panda` (the Franka Panda from example-robot-data: :func:`panda`) and
:mod:`.mesh_check` (the exact mesh distance by Pinocchio and coal, the independent check).
"""

from .panda import PANDA_HOME, panda, panda_urdf, robot_data_dir

__all__ = ["PANDA_HOME", "panda", "panda_urdf", "robot_data_dir"]
