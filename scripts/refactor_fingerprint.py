"""Fingerprints of what tdmp computes, to show that a refactor changed no number.

Hashes (SHA-256 of the float64 bytes) of generated problems, the Panda's kinematics (numpy and
CasADi), task-oriented fits, model switching and QP refinement. Run it before and after a
change and compare the two files: a pure refactor leaves every hash the same, bit for bit.

Usage::

    python scripts/refactor_fingerprint.py before.json [families,urdf,task,em,qp]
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


def main() -> None:
    out_path = sys.argv[1]
    which = sys.argv[2].split(",") if len(sys.argv) > 2 else ["families", "urdf", "task", "em",
                                                               "qp"]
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
    with open(out_path, "w") as handle:
        json.dump(out, handle, indent=1, default=str)
    print(f"{len(out)} fingerprints in {out_path}")


if __name__ == "__main__":
    main()
