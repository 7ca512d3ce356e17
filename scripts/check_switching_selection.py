"""Check (issue 32): model switching's query selection against the checked selection.

Fits :class:`tdmp.ModelSwitching` on generated two-sided families (a singular query
mid-domain, so several local models; 1-D and 2-D queries alternating) and prints, per problem,
what the fit's domain-wide check recorded: on how many verification grid queries the query
selection (eq. 24's prior and the nearest training query, no rollout; the default) chooses the
model the checked selection (every model rolled out, the feasible one of lowest task cost)
chooses, and the worst grid clearance with each rule against the task's clearance.

Usage::

    python scripts/check_switching_selection.py [--problems 6] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from tdmp.families import problem_family

import tdmp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print("| problem | models | grid queries | same model | worst clearance, query rule | "
          "worst clearance, checked rule | needed |")
    print("|---|---|---|---|---|---|---|")
    below = 0
    for family in problem_family(args.problems, random_state=args.seed, sides="two"):
        problem = family.problem
        started = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                model = tdmp.ModelSwitching(require_verified=False).fit(problem)
            except tdmp.TdmpError as exc:
                print(f"| {family.name} | fit refused: {exc} |")
                continue
        grid = model.verification_grid_
        differ = int(np.sum(model.model_index(grid)
                            != model.set_params(selection="checked").model_index(grid)))
        needed = problem.task.clearance
        below += model.query_selection_min_clearance_ < needed
        print(f"| {family.name} | {len(model.models_)} | {len(grid)} | "
              f"{100 * model.selection_agreement_:.1f} % ({differ} differ) | "
              f"{model.query_selection_min_clearance_:.4g} | "
              f"{model.checked_selection_min_clearance_:.4g} | {needed:.4g} |  "
              f"({time.perf_counter() - started:.0f} s)")
    print(f"problems where the query rule's worst grid clearance is below the clearance: "
          f"{below}")


if __name__ == "__main__":
    main()
