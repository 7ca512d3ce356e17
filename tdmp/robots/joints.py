"""Joint angles as every arm takes them: a float array with the arm's joints last."""

from __future__ import annotations

import numpy as np

from ..util.validation import TdmpError, as_float_array

__all__ = ["joint_angles"]


def joint_angles(q, n_joints: int) -> np.ndarray:
    """Joint angles ``q`` as a float array (..., n_joints), checked: one line naming the
    shape otherwise."""
    q = as_float_array(q, "joint angles")
    if q.ndim < 1 or q.shape[-1] != n_joints:
        raise TdmpError(f"joint angles: expected shape (..., {n_joints}), got {q.shape}")
    return q
