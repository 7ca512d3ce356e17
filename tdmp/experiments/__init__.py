"""The paper's experiments, by name: ``tdmp experiment NAME --out DIR``.

Each writes ``DIR/metrics.json``, ``DIR/table.md`` (a markdown table comparing the methods)
and paper-style PNG figures. The implementations live in :mod:`.comparison` (KR, LWR,
task-oriented and model switching over dense query grids), :mod:`.regression` (KR vs LWR,
Figs. 2 and 3), :mod:`.switching` (model switching's task M-step vs its LWR M-step) and
:mod:`.refinement` (QP vs PI2 vs PI^BB).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..validation import TdmpError

__all__ = ["EXPERIMENTS", "Experiment", "run_experiment"]


@dataclass(frozen=True)
class Experiment:
    """One registered experiment: which module runs it, on which scenarios."""

    description: str
    module: str
    scenarios: tuple[str, ...]


EXPERIMENTS = {
    "singular": Experiment("Figs. 1, 6: singular point behind an obstacle; KR, LWR, "
                           "task-oriented, switching", "comparison", ("singular_obstacle",)),
    "boundary": Experiment("Fig. 2: KR vs LWR near the boundary of the query range",
                           "regression", ("boundary",)),
    "irregular": Experiment("Fig. 3: KR vs LWR on irregularly spaced training queries",
                            "regression", ("irregular",)),
    "outlier": Experiment("Figs. 4, 5: 2-D query with an outlier demonstration; KR, LWR, "
                          "task-oriented, switching", "comparison", ("ellipse_outlier",)),
    "arm-approach": Experiment("Figs. 7, 8: two-link arm approaching task-space goals "
                               "(straight lines, extrapolation)", "comparison",
                               ("arm_approach",)),
    "arm-circles": Experiment("Figs. 9, 10: two-link arm drawing circles of a queried radius",
                              "comparison", ("arm_circles",)),
    "several-obstacles": Experiment("Fig. 11: several obstacles, 1-D goal query; KR, LWR, "
                                    "task-oriented, switching", "comparison",
                                    ("several_obstacles",)),
    "switching-m-step": Experiment("Model switching's M-step: eq. 18 task models inside EM vs "
                                   "RBF-LWR, on the paper's scenarios and a generated family",
                                   "switching", ()),
    "refinement": Experiment("Algorithm 1 step 1: QP refinement (OSQP) vs PI2 vs PI^BB on "
                             "the paper's problems and crossing demos", "refinement", ()),
}


def run_experiment(name: str, out) -> dict:
    """Run experiment ``name``, writing its files into ``out``; returns its metrics."""
    import importlib

    if name not in EXPERIMENTS:
        raise TdmpError(f"unknown experiment {name!r}; `tdmp experiment --list` names them "
                        f"({', '.join(EXPERIMENTS)})")
    experiment = EXPERIMENTS[name]
    module = importlib.import_module(f"{__name__}.{experiment.module}")
    return module.run(Path(out), scenarios=list(experiment.scenarios) or None)
