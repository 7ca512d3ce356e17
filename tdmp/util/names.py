"""The command-line names of the methods, without importing them (``tdmp --help`` stays fast).

:data:`tdmp.models.GENERALIZERS` and :func:`tdmp.refine.demonstrations.make_refiner` resolve these
names to classes; a test pins both lists to them.
"""

from __future__ import annotations

__all__ = ["GENERALIZER_NAMES", "REFINERS"]

#: ``tdmp fit --method``: the generalisers, in the order the documentation lists them.
GENERALIZER_NAMES = ("kr", "lwr", "task", "switching")

#: ``tdmp refine --method``: refinement methods and their one-line descriptions.
REFINERS = {"qp": "sequential QPs in OSQP", "pi2": "PI2 (per-step cost-to-go)",
            "pibb": "PI^BB (one cost per rollout)",
            "pibb-cma": "PI^BB with covariance matrix adaptation (PI2-CMA's update)"}
