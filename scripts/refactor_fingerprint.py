"""Fingerprints of what tdmp computes, to show that a refactor changed no number.

Hashes (SHA-256 of the float64 bytes) of generated problems, the Panda's kinematics (numpy and
CasADi), task-oriented fits, model switching and QP refinement; ``task-options`` and
``switching-options`` fit across the estimators' settings (kernels, effort, weight bases, arms,
certificates; M-steps, starts, selection rules, refinement in the loop, steps left out) and
record every fitted array, the metadata, the summary without its timings, generated movements
and the same model saved and loaded. Run it before and after a
change and compare the two files: a pure refactor leaves every hash the same, bit for bit.

Usage::

    python scripts/refactor_fingerprint.py before.json [families,urdf,task,em,qp,task-options,
                                                        switching-options]
    ... change the code ...
    python scripts/refactor_fingerprint.py after.json && diff before.json after.json
"""

from __future__ import annotations

import hashlib
import json
import re
import sys

import numpy as np

import tdmp


def digest(*arrays) -> str:
    hasher = hashlib.sha256()
    for array in arrays:
        hasher.update(np.ascontiguousarray(np.asarray(array, dtype=float)).tobytes())
    return hasher.hexdigest()[:16]


def _without_seconds(value):
    if isinstance(value, dict):
        return {k: _without_seconds(v) for k, v in value.items() if "seconds" not in k}
    if isinstance(value, list):
        return [_without_seconds(v) for v in value]
    return value


def model_fingerprint(model, problem) -> dict:
    """Every fitted array, the metadata and summary without timings, movements at 7 random
    queries, and those of the same model saved and loaded."""
    import tempfile

    bounds = np.asarray(problem.task.query_bounds)
    queries = bounds[:, 0] + (bounds[:, 1] - bounds[:, 0]) * np.random.default_rng(0).random(
        (7, len(bounds)))
    found = {"summary": re.sub(r"[0-9.]+(, [0-9.]+)* s\b", "", model.summary()),
             "arrays": {k: digest(v) for k, v in sorted(model.fitted_arrays().items())},
             "info": json.dumps(_without_seconds(model.fitted_info()), sort_keys=True,
                                default=str),
             "generated": digest(model.generate(queries).trajectories)}
    with tempfile.TemporaryDirectory() as folder:
        model.save(f"{folder}/model.npz")
        loaded = tdmp.load_model(f"{folder}/model.npz")
        found["loaded"] = digest(loaded.generate(queries, problem).trajectories)
    return found


def _fitted(estimator, problem) -> dict | str:
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return model_fingerprint(estimator.fit(problem), problem)
    except tdmp.TdmpError as exc:
        return f"error: {exc}"


def task_options() -> dict:
    """The task-oriented fit across its settings and kinds of problems."""
    from tdmp.problem.families import random_problem

    cases = {
        "several": ("several_obstacles", {}), "ellipse": ("ellipse_outlier", {}),
        "several kernels": ("several_obstacles", {"parameters": "kernels"}),
        "boundary absolute full": ("boundary", {"effort": "absolute", "weight_basis": "full"}),
        "irregular demos": ("irregular", {"weight_basis": "demos", "n_kernels": 3}),
        "arm": ("arm_approach", {}),
        "arm regressed": ("arm_approach", {"end_configuration": "regressed"}),
        "point post": ("point_post", {}),
        "several free": ("several_obstacles", {"certify": False, "optimise_kernels": True}),
    }
    out = {}
    for case, (name, settings) in cases.items():
        problem = tdmp.load_problem(name)
        out[f"task-options {case}"] = _fitted(tdmp.TaskOrientedRegression(**settings), problem)
    out["task-options family 2-D"] = _fitted(tdmp.TaskOrientedRegression(),
                                             random_problem(11, query_dim=2).problem)
    return out


def switching_options() -> dict:
    """Model switching across its settings, on the singular scenario and generated families."""
    from tdmp.problem.families import random_problem

    singular = tdmp.load_problem("singular_obstacle")
    cases = {"default": {}, "lwr": {"m_step": "lwr"}, "single": {"init": "single"},
             "checked certify": {"selection": "checked", "certify": True},
             "loop": {"refine_in_loop": True, "max_em_rounds": 3}, "no steps": {"steps": ()},
             "full": {"task_model": {"optimise_kernels": True}},
             "pi2": {"refine": "pi2", "random_state": 1}}
    out = {f"switching-options {case}": _fitted(tdmp.ModelSwitching(**settings), singular)
           for case, settings in cases.items()}
    for seed, settings in [(7, {"sides": "two", "query_dim": 2, "n_demos": 12}), (3, {}),
                           (5, {"obstacle": "ellipse", "outlier": True})]:
        drawn = random_problem(seed, **settings)
        out[f"switching-options {drawn.name}"] = _fitted(tdmp.ModelSwitching(), drawn.problem)
    return out


def main() -> None:
    out_path = sys.argv[1]
    which = sys.argv[2].split(",") if len(sys.argv) > 2 else [
        "families", "urdf", "task", "em", "qp", "task-options", "switching-options"]
    out = {}
    if "families" in which:
        for seed, settings in [(3, {}), (7, {"sides": "two"}), (11, {"query_dim": 2}),
                               (5, {"obstacle": "ellipse", "outlier": True}),
                               (9, {"grazing": 2, "n_demos": 12})]:
            drawn = tdmp.families.random_problem(seed, **settings)
            demos = drawn.problem.demos
            out[f"family {drawn.name}"] = [digest(demos.trajectories, demos.queries),
                                           json.dumps(drawn.description, sort_keys=True)]
    if "urdf" in which:
        import casadi as ca

        arm = tdmp.robots.panda()
        q = np.linspace(-0.5, 0.5, 7)[None]
        x = ca.SX.sym("q", 1, 7)
        forward = ca.Function("forward", [x], [ca.vertcat(*arm.forward_casadi(x))])
        out["panda"] = [digest(arm.forward(q), arm.sphere_positions(q), arm.sphere_jacobian(q),
                               np.array(forward(q[0]))), repr(arm)]
    if "task" in which:
        for name in ["several_obstacles", "ellipse_outlier"]:
            problem = tdmp.load_problem(tdmp.scenarios.scenario_path(name))
            model = tdmp.TaskOrientedRegression().fit(problem)
            out[f"task {name}"] = [digest(model.centers_, model.precisions_,
                                          model.output_weights_),
                                   model.verified_min_clearance_,
                                   [r["iterations"] for r in model.rounds_]]
    if "em" in which:
        problem = tdmp.load_problem(tdmp.scenarios.scenario_path("singular_obstacle"))
        model = tdmp.ModelSwitching().fit(problem)
        queries = np.linspace(*problem.task.query_bounds[0], 7)[:, None]
        # the summary without its timings
        out["switching"] = [digest(model.generate(queries).trajectories),
                            re.sub(r"[0-9.]+(, [0-9.]+)* s\b", "", model.summary())]
    if "qp" in which:
        problem = tdmp.load_problem(tdmp.scenarios.scenario_path("crossing_demos"))
        refined = tdmp.refine_demonstrations(problem, tdmp.QPRefinement())
        out["qp"] = [digest(refined.weights, refined.cost, refined.rollouts,
                            refined.min_clearance)]
    if "task-options" in which:
        out |= task_options()
    if "switching-options" in which:
        out |= switching_options()
    with open(out_path, "w") as handle:
        json.dump(out, handle, indent=1, default=str)
    print(f"{len(out)} fingerprints in {out_path}")


if __name__ == "__main__":
    main()
