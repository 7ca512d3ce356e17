"""The settings of :class:`tdmp.TaskOrientedRegression`, grouped by what they control and
checked in one place: :class:`TaskFitSettings`.

The estimator takes every setting as a keyword argument (scikit-learn's convention, so that
``get_params``, ``set_params`` and the command line's ``--param`` reach each one by name);
its constructor hands them to :class:`TaskFitSettings`, which checks them, and the
signature's defaults are the dataclass's (:data:`DEFAULTS`), written once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..problem.cost import FIT_END_VELOCITY_WEIGHT, FIT_END_WEIGHT
from ..regression.rbf_casadi import OUTPUT_WEIGHTS
from ..util.params import Settings
from ..util.validation import (
    TdmpError,
    check_choice,
    check_flag,
    check_fraction,
    check_positive,
    check_steps,
)
from .nlp_settings import LIFT_MODES
from .strategy import SOLVING_STEPS, TASK_FIT_STEPS

__all__ = ["DEFAULTS", "EFFORTS", "END_CONFIGURATIONS", "PARAMETERS", "SETTING_GROUPS",
           "WEIGHT_BASES", "TaskFitSettings"]

#: How the task cost's acceleration term is measured (``TaskOrientedRegression(effort=)``).
EFFORTS = ("relative", "absolute")
#: What eq. 18 is minimised over (``TaskOrientedRegression(parameters=)``).
PARAMETERS = ("weights", "kernels")
#: Where an arm's regressed end configuration goes (``TaskOrientedRegression(
#: end_configuration=)``): onto ``task_goal(q)``, or where the regression puts it.
END_CONFIGURATIONS = ("reach", "regressed")
#: The named spaces predictions may move in (``weight_basis=``; a rank is the other form).
WEIGHT_BASES = ("demos+smooth", "demos", "full")

#: What each setting controls: group -> its settings, in the order :class:`TaskFitSettings`
#: lists them.
SETTING_GROUPS = {
    "model": ("n_kernels", "parameters", "optimise_kernels", "output_weights",
              "kernel_candidates", "weight_basis", "smooth_directions", "max_sharpness",
              "kernel_proximity", "lift"),
    "cost": ("beta", "effort", "end_weight", "end_velocity_weight", "end_configuration"),
    "solves": ("steps", "collocation", "constraint_stride", "constraint_band",
               "safety_margin", "max_new_queries", "fixed_rounds", "max_rounds",
               "max_iterations"),
    "checks": ("verify_resolution", "require_verified", "certify", "certify_boxes",
               "certify_seconds", "certify_margin"),
    "reporting": ("progress",),
}

_WHERE = "TaskOrientedRegression"


@dataclass(frozen=True)
class TaskFitSettings(Settings):
    """Every setting of a task-oriented fit, checked; each is documented in
    :class:`tdmp.TaskOrientedRegression`'s parameters, and they are grouped
    (:data:`SETTING_GROUPS`) by what they control:

    * **model**: what eq. 18 is minimised over and in which space: the kernel count N, the
      parameters (output weights or kernels), whether the kernels are freed, how eta follows
      from the data, the weight basis and the kernels' bounds, and what the NLP lifts.
    * **cost**: the task cost's weight beta, how its acceleration term is measured, the
      arrival term's weights, and where an arm's regressed end configuration goes.
    * **solves**: which optional steps run, where the NLP is constrained (collocation
      queries, constrained samples, the safety margin), and the budgets of rounds and
      iterations.
    * **checks**: the grid check after each solve and the certificate after the fit.
    * **reporting**: progress lines (they change nothing in the fit).

    Raises
    ------
    TdmpError
        For a value a setting does not take, or two settings that contradict each other;
        one line that names the setting as ``TaskOrientedRegression NAME``.
    """

    # model
    n_kernels: int | None = None
    parameters: str = "weights"
    optimise_kernels: bool | str = "auto"
    output_weights: str = "least-squares"
    kernel_candidates: int = 3
    weight_basis: str | int = "demos+smooth"
    smooth_directions: int = 3
    max_sharpness: float = 4.0
    kernel_proximity: float = 0.1
    lift: str = "weights"
    # cost
    beta: float = 0.1
    effort: str = "relative"
    end_weight: float = FIT_END_WEIGHT
    end_velocity_weight: float = FIT_END_VELOCITY_WEIGHT
    end_configuration: str = "reach"
    # solves
    steps: tuple = TASK_FIT_STEPS
    collocation: int | None = None
    constraint_stride: int | None = None
    constraint_band: float = 0.1
    safety_margin: float = 1e-3
    max_new_queries: int = 32
    fixed_rounds: int = 10
    max_rounds: int = 6
    max_iterations: int = 500
    # checks
    verify_resolution: int | None = None
    require_verified: bool = True
    certify: bool = True
    certify_boxes: int = 10_000
    certify_seconds: float | None = None
    certify_margin: float = 1e-3
    # reporting
    progress: bool = False

    def __post_init__(self):
        for group in (self._check_model, self._check_cost, self._check_solves,
                      self._check_checks):
            self._store(group())
        self._store({"progress": check_flag(self.progress, f"{_WHERE} progress")})
        self._check_combinations()

    # ------------------------------------------------------------------ by group
    def _check_model(self) -> dict:
        optimise = self.optimise_kernels
        if not (isinstance(optimise, (bool, np.bool_))
                or (isinstance(optimise, str) and optimise == "auto")):
            raise TdmpError(f"{_WHERE} optimise_kernels: expected 'auto', True or False, got "
                            f"{optimise!r}")
        weight_basis = self.weight_basis
        if weight_basis not in WEIGHT_BASES:
            weight_basis = check_positive(weight_basis, f"{_WHERE} weight_basis "
                                          f"('demos+smooth', 'demos', 'full' or a rank)",
                                          integer=True)
        return {
            "n_kernels": _optional_count(self.n_kernels, "n_kernels"),
            "parameters": check_choice(self.parameters, PARAMETERS, f"{_WHERE} parameters"),
            "optimise_kernels": optimise if isinstance(optimise, str) else bool(optimise),
            "output_weights": check_choice(self.output_weights, OUTPUT_WEIGHTS,
                                           f"{_WHERE} output_weights"),
            "kernel_candidates": _count(self.kernel_candidates, "kernel_candidates"),
            "weight_basis": weight_basis,
            "smooth_directions": _count(self.smooth_directions, "smooth_directions",
                                        allow_zero=True),
            "max_sharpness": check_positive(self.max_sharpness, f"{_WHERE} max_sharpness"),
            "kernel_proximity": _weight(self.kernel_proximity, "kernel_proximity"),
            "lift": check_choice(self.lift, LIFT_MODES, f"{_WHERE} lift")}

    def _check_cost(self) -> dict:
        return {
            "beta": check_fraction(self.beta, f"{_WHERE} beta", below_one=True,
                                   why=" (alpha = 1 - beta weights imitation)"),
            "effort": check_choice(self.effort, EFFORTS, f"{_WHERE} effort"),
            "end_weight": _weight(self.end_weight, "end_weight"),
            "end_velocity_weight": _weight(self.end_velocity_weight, "end_velocity_weight"),
            "end_configuration": check_choice(self.end_configuration, END_CONFIGURATIONS,
                                              f"{_WHERE} end_configuration")}

    def _check_solves(self) -> dict:
        return {
            "steps": _checked_steps(self.steps, self.optimise_kernels),
            "collocation": (None if self.collocation is None else
                            _count(self.collocation, "collocation", allow_zero=True)),
            "constraint_stride": _optional_count(self.constraint_stride, "constraint_stride"),
            "constraint_band": _weight(self.constraint_band, "constraint_band"),
            "safety_margin": _weight(self.safety_margin, "safety_margin"),
            **{name: _count(getattr(self, name), name) for name in (
                "max_new_queries", "fixed_rounds", "max_rounds", "max_iterations")}}

    def _check_checks(self) -> dict:
        return {
            "verify_resolution": _optional_count(self.verify_resolution, "verify_resolution"),
            "require_verified": check_flag(self.require_verified,
                                           f"{_WHERE} require_verified"),
            "certify": check_flag(self.certify, f"{_WHERE} certify"),
            "certify_boxes": _count(self.certify_boxes, "certify_boxes"),
            "certify_seconds": (None if self.certify_seconds is None else check_positive(
                self.certify_seconds, f"{_WHERE} certify_seconds")),
            "certify_margin": _weight(self.certify_margin, "certify_margin")}

    def _check_combinations(self) -> None:
        if self.parameters == "kernels" and self.optimise_kernels is False:
            raise TdmpError(f"{_WHERE}: parameters='kernels' optimises the kernels, "
                            f"optimise_kernels=False keeps them fixed; choose one")
        if self.parameters == "kernels" and (set(self.steps) | {"sides"}) != set(
                TASK_FIT_STEPS):
            raise TdmpError(f"{_WHERE} steps: with parameters='kernels' the fit is one IPOPT "
                            f"phase over the kernels (steps may leave out 'sides' only), got "
                            f"{self.steps!r}")


def _count(value, name: str, allow_zero: bool = False) -> int:
    return check_positive(value, f"{_WHERE} {name}", integer=True, allow_zero=allow_zero)


def _optional_count(value, name: str) -> int | None:
    """None, or a positive integer setting."""
    return None if value is None else _count(value, name)


def _weight(value, name: str) -> float:
    """A weight or margin: finite and at least 0."""
    return check_positive(value, f"{_WHERE} {name}", allow_zero=True)


def _checked_steps(steps, optimise_kernels) -> tuple:
    """``steps`` as a tuple of known step names, in the order they run (``optimise_kernels``
    already checked)."""
    steps = check_steps(steps, TASK_FIT_STEPS, f"{_WHERE} steps")
    if not any(step in SOLVING_STEPS for step in steps):
        raise TdmpError(f"{_WHERE} steps: needs at least one of {', '.join(SOLVING_STEPS)}, "
                        f"got {steps!r}")
    if optimise_kernels is False and "feasibility" not in steps:
        raise TdmpError(f"{_WHERE} steps: optimise_kernels=False runs only the feasibility "
                        f"step, which steps leaves out")
    return tuple(step for step in TASK_FIT_STEPS if step in steps)


#: The settings' defaults: the estimator's signature reads them from here.
DEFAULTS = TaskFitSettings()
