"""The command-line names of the methods, without importing them (``tdmp --help`` stays fast).

:data:`tdmp.models.GENERALISERS` and :func:`tdmp.refine.demonstrations.make_refiner` resolve these
names to classes; a test pins both lists to them.
"""

from __future__ import annotations

__all__ = ["GENERALISER_NAMES", "REFINERS"]

#: ``tdmp fit --method``: the generalisers, in the order the documentation lists them.
GENERALISER_NAMES = ("kr", "lwr", "task", "switching")

#: ``tdmp refine --method``: refinement methods and their one-line descriptions.
REFINERS = {"qp": "sequential QPs in OSQP", "pi2": "PI2 (per-step cost-to-go)",
            "pibb": "PI^BB (one cost per rollout)",
            "pibb-cma": "PI^BB with covariance matrix adaptation (PI2-CMA's update)"}


def __getattr__(name: str):
    """The old (US) spellings, still served with a FutureWarning (imported here only, so
    that this module stays free of numpy)."""
    from .params import old_module_names

    return old_module_names(__name__, {"GENERALIZER_NAMES": "GENERALISER_NAMES"})(name)
