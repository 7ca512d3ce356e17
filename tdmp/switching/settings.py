"""The settings of :class:`tdmp.ModelSwitching`, grouped by what they control and checked in
one place: :class:`SwitchingSettings`, whose defaults the estimator's signature reads
(:data:`DEFAULTS`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..refine.demonstrations import REFINERS
from ..util.params import Settings
from ..util.validation import (
    TdmpError,
    check_choice,
    check_flag,
    check_fraction,
    check_positive,
    check_seed,
    check_steps,
)
from .em import LIKELIHOODS
from .local_settings import local_model_settings

__all__ = ["DEFAULTS", "SELECTIONS", "SETTING_GROUPS", "SWITCHING_INITS", "SWITCHING_STEPS",
           "SwitchingSettings"]

#: The optional steps of model switching (``ModelSwitching(steps=...)`` names the ones to
#: run): final models fitted on their own cells (else on the whole domain), EM's task models
#: on their side's member box (else on the box of their own samples), cells measured in the
#: movements' query metric (else in plain normalised queries), and refitting with the whole
#: task strategy the final models the domain-wide check finds wanting.
SWITCHING_STEPS = ("cells", "member-boxes", "query-metric", "escalation")
#: How EM starts (``ModelSwitching(init=...)``): one model holding every sample (Algorithm 1),
#: or one model per connected component of the passing graph.
SWITCHING_INITS = ("single", "sides")
#: How a query's local model is chosen (``ModelSwitching(selection=...)``): from the query
#: alone (eq. 24's prior and the nearest training query, no rollout), or by rolling out every
#: model's movement and checking its clearance and task cost.
SELECTIONS = ("query", "checked")

#: What each setting controls: group -> its settings, in the order
#: :class:`SwitchingSettings` lists them.
SETTING_GROUPS = {
    "em": ("beta", "sigma", "likelihood", "p_min", "num_min", "max_em_rounds", "init",
           "m_step", "neighbours", "random_state"),
    "refinement": ("refine", "refine_in_loop"),
    "local models": ("task_model", "task_options"),
    "prediction and checks": ("selection", "verify_resolution", "require_verified",
                              "certify", "certify_boxes"),
    "run": ("steps", "progress"),
}

_WHERE = "ModelSwitching"


@dataclass(frozen=True)
class SwitchingSettings(Settings):
    """Every setting of a model switching fit, checked; each is documented in
    :class:`tdmp.ModelSwitching`'s parameters, and they are grouped
    (:data:`SETTING_GROUPS`) by what they control:

    * **em**: Algorithm 1's scores (beta, eq. 22's spread and form, the thresholds), how EM
      starts and what its M-step fits, the passing graph's neighbours, and the seed.
    * **refinement**: the demonstrations' refinement before (or inside) the loop.
    * **local models**: the estimator every local task model is built from.
    * **prediction and checks**: how a query's model is chosen, the grid check and the
      certificate.
    * **run**: which optional steps run, and progress lines.

    Attributes
    ----------
    local : dict
        Derived, not a setting: the keyword arguments of every local
        :class:`tdmp.TaskOrientedRegression` (:func:`~tdmp.switching.local_settings.
        local_model_settings`).

    Raises
    ------
    TdmpError
        For a value a setting does not take, or two that contradict each other; one line
        that names the setting as ``ModelSwitching NAME``.
    """

    # em
    beta: float = 0.1
    sigma: float = 0.5
    likelihood: str = "paper"
    p_min: float = 0.5
    num_min: int = 2
    max_em_rounds: int = 8
    init: str = "sides"
    m_step: str = "task"
    neighbours: int | None = None
    random_state: int = 0
    # refinement
    refine: str = "qp"
    refine_in_loop: bool = False
    # local models
    # compared by the settings they give the local models (``local``): an estimator has no
    # equality of its own
    task_model: object = field(default=None, compare=False)
    task_options: dict | None = None
    # prediction and checks
    selection: str = "query"
    verify_resolution: int | None = None
    require_verified: bool = True
    certify: bool = False
    certify_boxes: int = 10_000
    # run
    steps: tuple = SWITCHING_STEPS
    progress: bool = False
    local: dict = field(default=None, init=False, repr=False)

    def __post_init__(self):
        self._store({"beta": check_fraction(self.beta, f"{_WHERE} beta", below_one=True),
                     "steps": check_steps(self.steps, SWITCHING_STEPS, f"{_WHERE} steps")})
        self._store(self._checked_em())
        refine = check_choice(self.refine, (*REFINERS, "none"), f"{_WHERE} refine")
        if self.refine_in_loop and refine == "none":
            raise TdmpError(f"{_WHERE} refine_in_loop: needs a refine method")
        self._store({"refine": refine, "refine_in_loop": bool(self.refine_in_loop),
                     "verify_resolution": (None if self.verify_resolution is None else
                                           check_positive(self.verify_resolution,
                                                          f"{_WHERE} verify_resolution",
                                                          integer=True)),
                     "require_verified": check_flag(self.require_verified,
                                                    f"{_WHERE} require_verified"),
                     "random_state": check_seed(self.random_state, f"{_WHERE} random_state",
                                                optional=False)})
        task_model, task_options, local = local_model_settings(self.beta, self.task_model,
                                                               self.task_options)
        self._store({"task_model": task_model, "task_options": task_options, "local": local,
                     "selection": check_choice(self.selection, SELECTIONS,
                                               f"{_WHERE} selection"),
                     "certify": check_flag(self.certify, f"{_WHERE} certify"),
                     "certify_boxes": check_positive(self.certify_boxes,
                                                     f"{_WHERE} certify_boxes", integer=True),
                     "progress": check_flag(self.progress, f"{_WHERE} progress")})

    def _checked_em(self) -> dict:
        num_min = check_positive(self.num_min, f"{_WHERE} num_min", integer=True,
                                 allow_zero=True)
        if num_min < 2:
            raise TdmpError(f"{_WHERE} num_min: a model needs at least 2 samples to regress "
                            f"from, got {num_min}")
        return {"sigma": check_positive(self.sigma, f"{_WHERE} sigma"),
                "likelihood": check_choice(self.likelihood, LIKELIHOODS,
                                           f"{_WHERE} likelihood"),
                "p_min": check_fraction(self.p_min, f"{_WHERE} p_min"), "num_min": num_min,
                "max_em_rounds": check_positive(self.max_em_rounds, f"{_WHERE} max_em_rounds",
                                                integer=True),
                "init": check_choice(self.init, SWITCHING_INITS, f"{_WHERE} init"),
                "m_step": check_choice(self.m_step, ("task", "lwr"), f"{_WHERE} m_step"),
                "neighbours": (None if self.neighbours is None else
                               check_positive(self.neighbours, f"{_WHERE} neighbours",
                                              integer=True))}


#: The settings' defaults: the estimator's signature reads them from here.
DEFAULTS = SwitchingSettings()
