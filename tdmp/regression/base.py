"""The interface every generaliser shares.

A generaliser maps queries to DMP parameters. ``fit(problem)`` learns from a problem's
demonstrations and returns the estimator; ``predict(queries)`` gives DMP weights (and goals,
when the task leaves them to the regression); ``generate(queries)`` rolls the movements out in
DMP space and task space and measures their clearance. Fitted attributes end in ``_``.

Regression target of demonstration i: its DMP weights flattened (d * n_basis values), followed
by its goal (d values) when the task's ``goal`` is ``None``.

What a model file holds, and its format version: :mod:`tdmp.regression.model_file`; what a
generaliser returns: :mod:`tdmp.regression.generated`.
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from ..problem.definition import Problem
from ..problem.feasibility import check_moving
from ..util.grid import check_batch_memory
from ..util.params import Parameterised, old_module_names
from ..util.validation import (
    ExtrapolationWarning,
    TdmpError,
    as_float_array,
    check_flag,
    check_magnitude,
    outside_bounds,
)
from .generated import Generated, Prediction
from .model_file import (
    write_model_file,
)
from .orientation import OrientationRegression

__all__ = ["Generaliser"]


#: Settings of how a fit reports, not of the model it makes: model files leave them out, so
#: a model fitted with progress lines and one without are the same file.
REPORTING_SETTINGS = ("progress",)


@contextmanager
def extrapolation_expected():
    """Silence :class:`tdmp.ExtrapolationWarning` inside: for callers that generate outside
    ``query_bounds`` on purpose (the paper's test queries beyond the training range)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        yield


class Generaliser(Parameterised, ABC):
    """Base class of the query-to-DMP regressions, and the protocol between estimators.

    Subclasses set ``method`` (the CLI name) and implement the abstract methods. What one
    estimator offers the others (model switching's local models, the orientation
    regression beside a pose model, the online executor, model files) is this protocol,
    and nothing private (``tests/test_structure.py`` checks that no module uses another's
    underscore names):

    ``fit_targets(queries, targets)``
        Learn from training queries (M, k) and regression targets (M, p): flattened DMP
        weights, and goals where they are regressed (:meth:`targets_from`). :meth:`fit`
        calls it with the problem's demonstrations.
    ``predict_targets(queries)``
        Regression targets (n, p) at queries already checked (:meth:`checked_queries`).
    ``fitted_arrays()``, ``fitted_info()``
        The fitted state for a model file: named arrays, and JSON-serialisable facts.
    ``restore_fitted(arrays, info)``, ``check_restored()``
        Set the fitted state from what those recorded, in one step; then check that it
        predicts finite targets of its own size (:func:`tdmp.load_model` calls both).
    ``predict_targets_and_models(queries, problem)``, ``local_targets(model_index, queries)``
        Targets and the local model that gives them; a model of one network answers with
        its own (model switching overrides both).
    ``resolve_problem(problem, where)``
        The problem a call generates for (given and checked, or the fitted one).
    """

    method: str = ""

    # ------------------------------------------------------------------ fitting
    def fit(self, problem: Problem) -> Generaliser:
        """Learn the query-to-weights map from ``problem``'s demonstrations.

        Returns
        -------
        self
        """
        if not isinstance(problem, Problem):
            raise TdmpError(f"fit: expected a tdmp.Problem, got {type(problem).__name__}")
        check_moving(problem, f"{type(self).__name__} fit")
        # A pose task: the method fits the positions as a 3-D point problem, then the
        # orientation weights are regressed beside them (tdmp.regression.orientation).
        self.pose_problem_ = problem if problem.is_pose else None
        self.orientation_ = None
        problem = problem.position_problem
        self.problem_ = problem
        self.dmp_ = problem.dmp
        self.times_ = problem.times
        self.query_dim_ = problem.demos.query_dim
        self.dim_ = problem.demos.dim
        self.goal_regressed_ = problem.task.goal is None
        # One BLAS/OpenMP thread while fitting: a threaded reduction may add in another
        # order, and the non-convex solves that follow can amplify a last-bit difference
        # into another local optimum. The same problem must give the same model whatever
        # OPENBLAS_NUM_THREADS / OMP_NUM_THREADS say (these matrices are small anyway).
        with threadpool_limits(limits=1):
            weights = problem.demo_weights()
            self.demo_weights_ = weights
            targets = self.targets_from(weights, problem.demos.trajectories[:, -1])
            self.fit_targets(problem.demos.queries, targets)
        if self.pose_problem_ is not None:
            self.orientation_ = OrientationRegression.fit(self._orientation_estimator(),
                                                          self.pose_problem_)
        return self

    def _orientation_estimator(self) -> Generaliser:
        """The unfitted regressor of a pose task's orientation weights for this method
        (:mod:`tdmp.regression.orientation` says which)."""
        raise TdmpError(f"{type(self).__name__}: has no regression of orientation weights, "
                        f"so it cannot fit a pose task")

    @property
    def is_pose(self) -> bool:
        """Whether the model generates poses (it was fitted on a pose task)."""
        return getattr(self, "orientation_", None) is not None

    def targets_from(self, weights: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Regression targets (M, p) from weights (M, d, n) and goals (M, d)."""
        flat = weights.reshape(weights.shape[0], -1)
        return np.hstack([flat, goals]) if self.goal_regressed_ else flat

    def split_targets(self, targets: np.ndarray):
        """Weights (M, d, n_basis) and goals (M, d) or None, from regression targets."""
        n_w = self.dim_ * self.dmp_.n_basis
        weights = targets[:, :n_w].reshape(-1, self.dim_, self.dmp_.n_basis)
        goals = targets[:, n_w:] if self.goal_regressed_ else None
        return weights, goals

    def _check_fitted(self) -> None:
        if not hasattr(self, "dmp_"):
            raise TdmpError(f"{type(self).__name__}: not fitted; call fit(problem) or load a "
                            f"model file first")

    def checked_queries(self, queries) -> np.ndarray:
        """``queries`` as a float array (n, k) of this model's query dimension (a flat
        array of whole queries is reshaped); one line naming what is wrong otherwise."""
        self._check_fitted()
        queries = check_magnitude(as_float_array(queries, "queries", ndim=(1, 2)), "queries")
        if queries.ndim == 1:
            if queries.size % self.query_dim_:
                raise TdmpError(f"queries: expected {self.query_dim_} value(s) per query, "
                                f"got {queries.size}")
            queries = queries.reshape(-1, self.query_dim_)
        if queries.shape[1] != self.query_dim_:
            raise TdmpError(f"queries: expected {self.query_dim_} value(s) per query, got "
                            f"{queries.shape[1]}")
        return queries

    # ------------------------------------------------------------------ prediction
    def predict(self, queries, problem: Problem | None = None) -> Prediction:
        """The DMP weights (and regressed goals) of the movements :meth:`generate` rolls out
        for ``queries``: ``DMP.rollout(weights, start, goal, times)`` with the task's start
        and goal (the regressed goal where the task has none) is ``generate``'s movement.

        The weights are the regression's corrected by :meth:`tdmp.DMP.arrive` (the movement
        ends at its goal, at rest), which needs the query's start and goal: a model loaded
        from a file needs ``problem``. :meth:`regression_weights` is the regression's own
        output, before that correction.

        Parameters
        ----------
        queries : array_like, shape (n, k)
        problem : Problem, optional
            As in :meth:`generate`.

        Returns
        -------
        Prediction
            ``weights`` (n, d, n_basis) and ``goals`` (n, d), the regressed goals (moved onto
            ``task_goal(q)`` where :meth:`reaches_task_goal`) or ``None`` when the task
            gives them. For a pose task the weights are (n, 6, n_basis): the 3
            position rows, then the 3 orientation rows (as :meth:`tdmp.CartesianDMP.imitate`,
            both arrived); goals are positions.
        """
        queries = self.checked_queries(queries)
        pose_problem = self.resolve_problem(problem, "predict")
        problem = pose_problem.position_problem
        targets, _ = self.predict_targets_and_models(queries, problem)
        weights, starts, goals = self.movement_parameters(problem, queries, targets)
        if self.is_pose:
            dmp = pose_problem.orientation_dmp
            orientation = dmp.arrive(self.orientation_.predict(queries),
                                     pose_problem.start_orientations(queries),
                                     pose_problem.goal_orientations(queries), self.times_)
            weights = np.concatenate([weights, orientation], axis=1)
        return Prediction(weights, goals if self.goal_regressed_ else None)

    def regression_weights(self, queries) -> Prediction:
        """The regression's own output for ``queries``: weights (n, d, n_basis) and regressed
        goals (or ``None``), before :meth:`tdmp.DMP.arrive` (so a movement rolled out from
        them need not end at its goal or at rest; :meth:`predict` gives the movement's)."""
        queries = self.checked_queries(queries)
        weights, goals = self.split_targets(self.predict_targets(queries))
        if self.is_pose:
            weights = np.concatenate([weights, self.orientation_.predict(queries)], axis=1)
        return Prediction(weights, goals)

    def predict_weights(self, queries, problem: Problem | None = None) -> np.ndarray:
        """The weights of :meth:`predict`: shape (n, d, n_basis)."""
        return self.predict(queries, problem)[0]

    def model_index(self, queries) -> np.ndarray:
        """Which local model answers each query (always 0 for a single model)."""
        return np.zeros(len(self.checked_queries(queries)), dtype=int)

    def generate(self, queries, problem: Problem | None = None, *,
                 strict: bool = False) -> Generated:
        """Roll out the movements for ``queries``.

        Parameters
        ----------
        queries : array_like, shape (n, k)
        problem : Problem, optional
            Supplies starts, goals, obstacles and the task-space map; default the problem
            the model was fitted on (required after loading a model file).
        strict : bool
            Refuse queries outside the task's ``query_bounds`` (TdmpError). Otherwise they
            are generated with a :class:`tdmp.ExtrapolationWarning`: the model extrapolates
            there, and no fit checked its clearance.
        """
        strict = check_flag(strict, "generate strict")
        queries = self.checked_queries(queries)
        if len(queries) == 0:
            raise TdmpError("generate: no queries given")
        problem = self.resolve_problem(problem)
        _, outside = outside_bounds(queries, problem.task.query_bounds)
        if outside and strict:
            raise TdmpError(f"generate: {outside}; refused with strict=True")
        if outside:
            warnings.warn(f"{outside}; generating them anyway (extrapolation)",
                          ExtrapolationWarning, stacklevel=2)
        check_batch_memory(len(queries), self.times_.size, self.dim_,
                           f"generate for {len(queries)} queries")
        pose_problem, problem = problem, problem.position_problem
        targets, model_index = self.predict_targets_and_models(queries, problem)
        weights, starts, goals = self.movement_parameters(problem, queries, targets)
        # DMP.rollout of validated (n, d, n_basis) and (n, d) arrays is this product
        trajectories = self.dmp_.rollout_map(self.times_).evaluate(weights, starts, goals)
        generated = Generated(queries=queries, times=self.times_, weights=weights,
                              starts=starts, goals=goals, trajectories=trajectories,
                              model_index=model_index, task=problem.task)
        if self.is_pose:
            self._add_orientations(generated, pose_problem)
        return generated

    def _add_orientations(self, generated: Generated, problem: Problem) -> None:
        """Make ``generated`` poses: the regressed orientation weights corrected by
        :meth:`tdmp.QuaternionDMP.arrive` (the orientation ends exactly at its goal, at
        rest), rolled out beside the positions."""
        queries = generated.queries
        dmp = problem.orientation_dmp
        starts = problem.start_orientations(queries)
        goals = problem.goal_orientations(queries)
        weights = dmp.arrive(self.orientation_.predict(queries), starts, goals, self.times_)
        quaternions = dmp.rollout(weights, starts, goals, self.times_)
        generated.weights = np.concatenate([generated.weights, weights], axis=1)
        generated.starts = np.concatenate([generated.starts, starts], axis=1)
        generated.goals = np.concatenate([generated.goals, goals], axis=1)
        generated.trajectories = np.concatenate([generated.trajectories, quaternions], axis=2)

    def executor(self, query, problem: Problem | None = None, *, goal_filter="default",
                 strict: bool = False):
        """The movement for one ``query``, to execute online one control period at a time.

        Stepping it with nothing changed reproduces :meth:`generate`'s movement for the
        query (positions, velocities, accelerations, to rounding); a new query, goal or
        state can be given at any step (:class:`tdmp.regression.model_executor.ModelExecutor`).

        Parameters
        ----------
        query : array_like, shape (k,) or (1, k)
        problem : Problem, optional
            As in :meth:`generate`.
        goal_filter : float, None or "default"
            alpha_g of the goal filter (:class:`tdmp.Executor`).
        strict : bool
            As in :meth:`generate`: refuse a query outside ``query_bounds`` (here and at
            every later query); otherwise it is executed with an
            :class:`tdmp.ExtrapolationWarning`.

        Returns
        -------
        tdmp.regression.model_executor.ModelExecutor
        """
        from .model_executor import ModelExecutor

        return ModelExecutor(self, query, problem, goal_filter=goal_filter, strict=strict)

    def local_targets(self, model_index: int, queries: np.ndarray) -> np.ndarray:
        """Regression targets of local model ``model_index`` at validated ``queries`` (a
        single model: its own)."""
        return self.predict_targets(queries)

    def predict_targets_and_models(self, queries: np.ndarray, problem: Problem):
        """(regression targets, model index) for validated ``queries`` on ``problem``; a
        model that chooses between local models by their movements overrides this."""
        return self.predict_targets(queries), np.zeros(len(queries), dtype=int)

    def reaches_task_goal(self, problem: Problem) -> bool:
        """Whether this model's movements end at ``task_goal(q)`` on ``problem``: the
        regressed end configuration moved onto it (:mod:`tdmp.problem.goal_reach`) before
        the rollout. KR and LWR regress it only (False); the task-oriented fit and model
        switching override this."""
        return False

    def movement_parameters(self, problem: Problem, queries, targets):
        """(weights, starts, goals) of the DMPs that regression ``targets`` describe at
        ``queries``: goals from the targets when regressed (moved onto ``task_goal(q)``
        where :meth:`reaches_task_goal`), from the task otherwise.

        The weights are the regressed ones corrected by :meth:`tdmp.DMP.arrive`, so that
        every generated movement ends exactly at its goal and at rest (docs/contract.md),
        whichever method and optimum produced them; a fit that verifies its movements
        verifies these.
        """
        weights, goals = self.split_targets(targets)
        if goals is None:
            goals = problem.goals(queries)
        elif self.reaches_task_goal(problem):
            goals = problem.task.reached_goals(queries, goals)
        starts = problem.starts(queries)
        dmp = problem.dmp
        # what DMP.arrive would check, on arrays made here: the task validated each start
        # and goal (finite vectors), the regression's targets are float arrays
        if starts.shape != weights.shape[:2] or goals.shape != weights.shape[:2]:
            raise TdmpError(f"the task's starts {starts.shape} and goals {goals.shape} do "
                            f"not match the model's {weights.shape[1]}-D movements")
        if not np.isfinite(weights).all():
            raise TdmpError("the model predicts weights that are NaN or infinite")
        return (dmp.arrive_arrays(weights, starts, goals, dmp.rollout_map(problem.times)),
                starts, goals)

    def resolve_problem(self, problem: Problem | None, where: str = "generate") -> Problem:
        """The problem to generate for: ``problem`` (checked against this model), or the
        one the model was fitted on; a model loaded from a file needs one (``where`` names
        the call in the message)."""
        if problem is None:
            problem = getattr(self, "pose_problem_", None) or getattr(self, "problem_", None)
            if problem is None:
                raise TdmpError(f"{where}: this model was loaded from a file; pass the "
                                f"problem ({where}(queries, problem=...))")
            return problem
        self.check_compatible(problem)
        return problem

    def check_compatible(self, problem: Problem, where: str = "model") -> None:
        """Raise unless ``problem`` has this model's DMP settings, times and dimensions."""
        self._check_fitted()
        if not isinstance(problem, Problem):
            raise TdmpError(f"{where}: expected a tdmp.Problem, got {type(problem).__name__}")
        other = f"{where}: was fitted on another problem"
        if problem.is_pose != self.is_pose:
            kinds = ("a pose task (position and orientation)", "a task without orientation")
            mine, theirs = (kinds if self.is_pose else kinds[::-1])
            raise TdmpError(f"{other}: it was fitted on {mine}, this problem is {theirs}")
        problem = problem.position_problem
        for name, mine, theirs in (("query dimension", self.query_dim_,
                                    problem.demos.query_dim),
                                   ("DMP dimension", self.dim_, problem.demos.dim),
                                   ("goal regressed", self.goal_regressed_,
                                    problem.task.goal is None)):
            if mine != theirs:
                raise TdmpError(f"{other}: its {name} is {mine}, this problem's {theirs}")
        if not problem.dmp.same_system(self.dmp_):
            raise TdmpError(f"{other}: it has {self.dmp_!r}, this problem {problem.dmp!r}")
        if problem.times.shape != self.times_.shape or not np.allclose(problem.times,
                                                                        self.times_):
            raise TdmpError(f"{other}: its movements have {self.times_.size} sample times "
                            f"{'' if problem.times.size != self.times_.size else 'at other times '}"
                            f"where this problem's have {problem.times.size}")

    # ------------------------------------------------------------------ model files
    def save(self, path) -> Path:
        """Write the fitted model to an ``.npz`` model file (atomically,
        :func:`tdmp.regression.model_file.write_model_file`)."""
        self._check_fitted()
        return write_model_file(self, path)

    def model_params(self) -> dict:
        """The settings that define the model: :meth:`get_params` without those of
        :data:`REPORTING_SETTINGS` (what model files record)."""
        return {name: value for name, value in self.get_params().items()
                if name not in REPORTING_SETTINGS}

    def summary(self) -> str:
        """One line on the fitted model, for the command line."""
        params = ", ".join(f"{key}={value!r}" for key, value in self.get_params().items())
        return f"{type(self).__name__}({params})"

    def fitted_info(self) -> dict:
        """JSON-serialisable facts about the fit (solver statistics, say) for model files."""
        return {}

    @abstractmethod
    def fit_targets(self, queries: np.ndarray, targets: np.ndarray) -> None:
        """Learn from training queries (M, k) and regression targets (M, p)."""

    @abstractmethod
    def predict_targets(self, queries: np.ndarray) -> np.ndarray:
        """Regression targets (n, p) for validated queries (n, k)."""

    @abstractmethod
    def fitted_arrays(self) -> dict:
        """The fitted state as named arrays, for model files."""

    @abstractmethod
    def restore_fitted(self, arrays: dict, info: dict) -> None:
        """Set the fitted state from what :meth:`fitted_arrays` (``arrays``) and
        :meth:`fitted_info` (``info``) recorded, in one step."""

    def check_restored(self) -> None:
        """A restored model must predict targets of its own size, finite, at a query: arrays
        that disagree with the metadata (or with each other) fail here, not in a user's
        ``generate``."""
        expected = self.dim_ * self.dmp_.n_basis + (self.dim_ if self.goal_regressed_ else 0)
        for name in ("queries_", "centers_", "precisions_"):
            array = getattr(self, name, None)
            if array is not None and (np.ndim(array) != 2
                                      or np.shape(array)[1] != self.query_dim_):
                raise TdmpError(f"its {name.rstrip('_')} have shape {np.shape(array)}, the "
                                f"metadata says {self.query_dim_}-D queries")
        with np.errstate(all="ignore"):
            targets = np.asarray(self.probe_targets(np.zeros((1, self.query_dim_))))
        if (targets.ndim != 2 or targets.shape[1] != expected
                or not np.all(np.isfinite(targets))):
            raise TdmpError(f"its arrays predict targets of shape {targets.shape} (finite: "
                            f"{bool(np.all(np.isfinite(targets)))}), the metadata says "
                            f"(1, {expected})")

    def probe_targets(self, probe: np.ndarray) -> np.ndarray:
        """What :meth:`check_restored` checks: the targets at ``probe`` (1, k)."""
        return self.predict_targets(probe)

#: The old (US) spellings, still served with a FutureWarning.
__getattr__ = old_module_names(__name__, {"Generalizer": "Generaliser"})
