"""An arm's regressed end configuration moved onto its task-space target.

A task with an arm, ``goal=None`` and ``TaskCost(task_goal=...)`` regresses the joint-space
goal; joint configurations blended between demonstrations do not put the tip on the blended
target. :func:`reached_goals` moves each regressed configuration onto ``task_goal(q)`` by
:data:`REACH_STEPS` damped Gauss-Newton steps of the arm's forward kinematics,

    g <- g + J^T (J J^T + mu I)^-1 (x* - p(g)),   mu = REACH_DAMPING tr(J J^T) / m,

the least change of the configuration that removes the task-space error to first order, so
the configuration stays on the side (elbow, wrist, the way round an obstacle) that the
regression put it on. The steps are written once, as a CasADi function
(:func:`reach_function`) that the task NLP calls on its symbols and the numpy side evaluates:
what the fit constrains and what ``generate`` rolls out are the same goal.
"""

from __future__ import annotations

import weakref

import numpy as np

from ..util.validation import TdmpError

__all__ = ["REACH_DAMPING", "REACH_STEPS", "reach_function", "reach_linearisation",
           "reached_goals"]

#: Gauss-Newton steps from the regressed configuration: from a few centimetres off, the
#: error falls quadratically (to micrometres in three); five leave room for a worse start.
REACH_STEPS = 5
#: Levenberg damping, relative to the mean of J J^T's eigenvalues: negligible where the arm
#: is well conditioned, a bounded step near a singular (stretched) configuration.
REACH_DAMPING = 1e-4

_FUNCTIONS: dict[int, tuple] = {}


def _functions(space) -> tuple:
    """(:func:`reach_function`'s function, the function (g, target) -> (g', d g' / d g)),
    built once per arm."""
    import casadi as ca

    key = id(space)
    cached = _FUNCTIONS.get(key)
    if cached is not None and cached[0]() is space:
        return cached[1:]
    n = space.n_joints
    q = ca.SX.sym("q", n)
    target = ca.SX.sym("target", space.workspace_dim)
    tip = ca.vertcat(*space.forward_casadi(q.T))
    jacobian = ca.jacobian(tip, q)
    gram = ca.mtimes(jacobian, jacobian.T)
    m = gram.shape[0]
    damping = REACH_DAMPING * ca.trace(gram) / m
    step = ca.mtimes(jacobian.T, ca.solve(gram + damping * ca.SX.eye(m), target - tip))
    one = ca.Function("reach_step", [q, target], [q + step])
    reached = q
    for _ in range(REACH_STEPS):
        reached = one(reached, target)
    function = ca.Function("reach", [q, target], [reached])
    linear = ca.Function("reach_linear", [q, target], [reached, ca.jacobian(reached, q)])
    _FUNCTIONS[key] = (weakref.ref(space), function, linear)
    return function, linear


def reach_function(space):
    """The CasADi function ``(g (n,), target (m,)) -> g' (n,)`` of :data:`REACH_STEPS`
    damped Gauss-Newton steps of ``space.forward_casadi`` (an arm of n joints whose tip is
    m-D), built once per arm."""
    return _functions(space)[0]


def reach_linearisation(space, goal, target) -> tuple[np.ndarray, np.ndarray]:
    """The reach of one regressed end configuration ``goal`` (n,) onto ``target`` (m,) and
    its Jacobian in the configuration: (g' (n,), d g' / d g (n, n)). The task NLP moves the
    regressed goal through this affine map, taken at each constrained query's regressed
    end configuration (LWR's, then the last solve's, as a sequence of convex programs takes
    its model anew): exact second derivatives of the Gauss-Newton steps make IPOPT's
    Hessian indefinite (25 times the iterations on a Panda fit). What the fit verifies and
    ``generate`` rolls out is the exact reach; the map is only the NLP's model of it."""
    linear = _functions(space)[1]
    reached, jacobian = linear(np.asarray(goal, dtype=float), np.asarray(target, dtype=float))
    return np.array(reached).ravel(), np.array(jacobian)


def reached_goals(space, goals, targets) -> np.ndarray:
    """Regressed end configurations ``goals`` (M, n) moved onto task-space ``targets``
    (M, m) by :func:`reach_function`: shape (M, n).

    Raises
    ------
    TdmpError
        Where a step is not finite (a target the arm's kinematics cannot be linearised
        towards).
    """
    goals = np.asarray(goals, dtype=float)
    targets = np.asarray(targets, dtype=float)
    if not len(goals):
        return goals.copy()
    function = reach_function(space).map(len(goals))
    reached = np.array(function(goals.T, targets.T)).T.reshape(goals.shape)
    if not np.isfinite(reached).all():
        row = int(np.flatnonzero(~np.isfinite(reached).all(axis=1))[0])
        raise TdmpError(f"the end configuration moved onto task_goal {targets[row]} is not "
                        f"finite (from the regressed {goals[row]})")
    return reached
