"""The settings of :class:`tdmp.PI2` (and its PI^BB variants), grouped by what they control
and checked in one place: :class:`PI2Settings`, whose defaults the refiner's signature reads
(:data:`DEFAULTS`)."""

from __future__ import annotations

from dataclasses import dataclass

from ..problem.cost import END_VELOCITY_WEIGHT, END_WEIGHT
from ..util.params import Settings
from ..util.validation import TdmpError, check_choice, check_fraction, check_positive, check_seed

__all__ = ["DEFAULTS", "DEFAULT_DECAY", "SETTING_GROUPS", "VARIANTS", "PI2Settings"]

#: The sampling methods (``PI2(variant=)``).
VARIANTS = ("pi2", "pibb", "pibb-cma")
#: Exploration decay per update when ``decay`` is None: PI2 and PI^BB shrink their isotropic
#: noise; PI^BB-CMA adapts its covariance instead.
DEFAULT_DECAY = {"pi2": 0.97, "pibb": 0.97, "pibb-cma": 1.0}

#: What each setting controls: group -> its settings, in the order :class:`PI2Settings` lists
#: them.
SETTING_GROUPS = {
    "updates": ("variant", "n_updates", "n_rollouts", "h", "reuse", "random_state"),
    "exploration": ("exploration", "decay", "min_exploration", "covariance_rate"),
    "cost": ("beta", "pull", "penalty", "safety_margin", "end_weight", "end_velocity_weight"),
}


@dataclass(frozen=True)
class PI2Settings(Settings):
    """Every setting of a sampling-based refinement, checked; each is documented in
    :class:`tdmp.PI2`'s parameters, and they are grouped (:data:`SETTING_GROUPS`) by what
    they control:

    * **updates**: the method, how many updates of how many rollouts, the probability
      weighting's sharpness, the rollouts reused, and the seed.
    * **exploration**: the noise, its decay and (PI^BB-CMA) its covariance's adaptation.
    * **cost**: what a rollout is charged (:mod:`tdmp.refine.demo_cost`).

    Raises
    ------
    TdmpError
        For a value a setting does not take; one line that names it as ``PI2 NAME``.
    """

    # updates
    variant: str = "pi2"
    n_updates: int = 100
    n_rollouts: int = 10
    h: float = 10.0
    reuse: int = 5
    random_state: int = 0
    # exploration
    exploration: float = 0.5
    decay: float | None = None
    min_exploration: float = 0.05
    covariance_rate: float = 0.2
    # cost
    beta: float = 0.5
    pull: float = 0.0
    penalty: float = 1e4
    safety_margin: float = 1e-3
    end_weight: float = END_WEIGHT
    end_velocity_weight: float = END_VELOCITY_WEIGHT

    def __post_init__(self):
        self._store(self._checked_updates() | self._checked_exploration() | {
            "beta": check_fraction(self.beta, "PI2 beta"),
            **{name: check_positive(getattr(self, name), f"PI2 {name}", allow_zero=True)
               for name in ("pull", "penalty", "safety_margin", "end_weight",
                            "end_velocity_weight")}})

    def _checked_updates(self) -> dict:
        n_rollouts = check_positive(self.n_rollouts, "PI2 n_rollouts", integer=True)
        if n_rollouts < 2:
            raise TdmpError("PI2 n_rollouts: need at least 2 rollouts per update")
        return {"variant": check_choice(self.variant, VARIANTS, "PI2 variant"),
                "n_updates": check_positive(self.n_updates, "PI2 n_updates", integer=True),
                "n_rollouts": n_rollouts, "h": check_positive(self.h, "PI2 h"),
                "reuse": check_positive(self.reuse, "PI2 reuse", integer=True,
                                        allow_zero=True),
                "random_state": check_seed(self.random_state, "PI2 random_state",
                                           optional=False)}

    def _checked_exploration(self) -> dict:
        exploration = check_positive(self.exploration, "PI2 exploration")
        if exploration < 1e-12:
            raise TdmpError(f"PI2 exploration: {self.exploration!r} of the weight spread is "
                            f"below the weights' floating-point resolution (it underflows to "
                            f"no noise); give at least 1e-12")
        decay = None if self.decay is None else check_positive(self.decay, "PI2 decay")
        if decay is not None and decay > 1.0:
            raise TdmpError(f"PI2 decay: must be in (0, 1], got {self.decay}")
        covariance_rate = check_fraction(self.covariance_rate, "PI2 covariance_rate")
        if covariance_rate == 0:
            raise TdmpError("PI2 covariance_rate: must be in (0, 1], got 0")
        return {"exploration": exploration, "decay": decay,
                "min_exploration": check_fraction(self.min_exploration,
                                                  "PI2 min_exploration"),
                "covariance_rate": covariance_rate}


#: The settings' defaults: the refiner's signature reads them from here.
DEFAULTS = PI2Settings()
