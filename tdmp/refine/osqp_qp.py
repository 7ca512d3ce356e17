"""OSQP as the QP refinement uses it: one solver per sparsity pattern of a demonstration's step
QPs, set up once and updated in place (no scipy on the way), with OSQP's status checked on
every solve and one BLAS thread inside it.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import osqp as _osqp_module

from ..util.validation import exception_line

__all__ = ["OSQP_DEFAULTS", "OSQP_INDEX", "OSQP_INFINITY", "CSCMatrix", "FixedPatternQP",
           "OSQPFailure", "OSQPInfeasible", "OSQPUnbounded", "PatternedOSQP", "one_blas_thread",
           "osqp_extension_settings", "sparsity_patterns", "thread_controller",
           "unconstrained_minimiser", "upper_triangle"]


#: The OSQP settings of every refinement QP (``QPRefinement(osqp=...)`` overrides them).
#: Polishing off: OSQP 1.x prints "Polishing not needed" on every solve without active
#: constraints, verbose or not (osqp/osqp#785); steps are judged on the exact merit.
OSQP_DEFAULTS = {"verbose": False, "eps_abs": 1e-4, "eps_rel": 1e-4, "polishing": False,
                 "max_iter": 20000, "warm_starting": True}


class OSQPInfeasible(Exception):
    """OSQP found the QP primal infeasible."""


class OSQPFailure(Exception):
    """OSQP stopped without a solution (the message says why)."""


class OSQPUnbounded(OSQPFailure):
    """OSQP found the QP dual infeasible (unbounded below)."""


class CSCMatrix:
    """A column-compressed matrix as OSQP's extension reads it (no scipy on the way: its
    constructors' checks cost more than the QP's setup here). OSQP keeps pointers into
    these arrays, so the instance that set up a solver holds them."""

    def __init__(self, shape, data, indices, indptr):
        self.shape, self.data = shape, data
        self.indices = np.ascontiguousarray(indices, dtype=OSQP_INDEX)
        self.indptr = np.ascontiguousarray(indptr, dtype=OSQP_INDEX)
        self.nnz = data.size


#: OSQP's index type (32-bit unless built with OSQP_USE_LONG) and its "infinity".
OSQP_INDEX = np.int64 if _osqp_module.ext_builtin.OSQP_USE_LONG else np.int32
OSQP_INFINITY = float(_osqp_module.ext_builtin.OSQP_INFTY)


def osqp_extension_settings(settings: dict):
    """OSQP's settings struct: its defaults, then ``settings`` (as ``osqp.OSQP.setup`` sets
    them, with its two names that are not fields: ``solver_type``, ``cg_preconditioner``)."""
    ext = _osqp_module.ext_builtin
    struct = ext.OSQPSettings()
    ext.osqp_set_default_settings(struct)
    for name, value in settings.items():
        if name == "solver_type":
            struct.linsys_solver = (ext.osqp_linsys_solver_type.OSQP_DIRECT_SOLVER
                                    if value == "direct"
                                    else ext.osqp_linsys_solver_type.OSQP_INDIRECT_SOLVER)
        elif name == "cg_preconditioner":
            struct.cg_precond = (ext.OSQP_DIAGONAL_PRECONDITIONER if value == "diagonal"
                                 else ext.OSQP_NO_PRECONDITIONER)
        else:
            setattr(struct, name, value)
    return struct


class PatternedOSQP:
    """One OSQP instance with a fixed sparsity pattern: set up once, then updated.

    Variables: the step u (p). Rows: the linearised distance rows (dense), then, if ``box``,
    the trust-region box (the identity). P is stored as its dense upper triangle.

    OSQP's extension (``osqp.ext_builtin``, the builtin algebra) is called directly: the
    ``osqp.OSQP`` wrapper's setup converts and checks its scipy matrices and copies them
    (tril, triu, astype: about as long as OSQP's own setup on these QPs), and its ``solve``
    builds a namespace of every info field. The data it hands over are the same (bounds
    clipped at OSQP's infinity, P's upper triangle, float64), so are the solutions.
    ``seconds`` collects OSQP's own time (setup, update and solve) of every solve.
    """

    def __init__(self, p: int, n_rows: int, box: bool, settings: dict):
        self.p, self.n_rows, self.box = p, n_rows, box
        self.settings = settings
        self.solver = None
        # csc storage order of the upper triangle: column by column, rows 0..j.
        self.upper_rows, self.upper_cols = upper_triangle(p)
        self.column_height = n_rows + int(box)
        self.seconds = []

    def _p_values(self, hessian):
        return hessian[self.upper_rows, self.upper_cols]

    def _a_values(self, rows):
        if not self.box:
            return rows.ravel(order="F")
        # Column j holds the n_rows distance entries, then the box row n_rows + j.
        return np.vstack([rows, np.ones((1, self.p))]).ravel(order="F")

    def _setup(self, hessian, gradient, rows, lower, upper):
        p, n_rows = self.p, self.n_rows
        ext = _osqp_module.ext_builtin
        p_pointers, a_rows, a_pointers = sparsity_patterns(p, n_rows, self.box)
        self.P = CSCMatrix((p, p), self._p_values(hessian), self.upper_rows, p_pointers)
        m = n_rows + p * self.box
        self.A = CSCMatrix((m, p), self._a_values(rows), a_rows, a_pointers)
        try:
            # The builtin algebra by name: it gives the same results on every machine
            # (osqp.OSQP would pick MKL where installed).
            self.solver = ext.OSQPSolver(ext.CSC(self.P), gradient, ext.CSC(self.A),
                                         lower, upper, m, p,
                                         osqp_extension_settings(self.settings))
            if "rho" in self.settings:   # as osqp.OSQP.setup does
                self.solver.update_rho(self.settings["rho"])
        except Exception as exc:  # OSQP's setup refuses data it cannot scale or bound
            self.solver = None
            raise OSQPFailure(f"setup failed ({exception_line(exc)})") from None

    def solve(self, hessian, gradient, rows, lower, upper):
        """(u, y); raises OSQPInfeasible or OSQPFailure."""
        gradient = np.ascontiguousarray(gradient, dtype=float)
        lower = np.maximum(lower, -OSQP_INFINITY)
        upper = np.minimum(upper, OSQP_INFINITY)
        if self.solver is None:
            self._setup(hessian, gradient, rows, lower, upper)
        else:
            # Vectors and matrices together: updating l or u alone after a matrix update
            # can leave stale bounds in OSQP 1.x (a solve then reports on the old bounds).
            self.solver.update_data_vec(q=gradient, l=lower, u=upper)
            self.solver.update_data_mat(P_x=self._p_values(hessian), P_i=None,
                                        A_x=self._a_values(rows), A_i=None)
        try:
            self.solver.solve()
        except Exception as exc:
            raise OSQPFailure(f"solve failed ({exception_line(exc)})") from None
        info = self.solver.info
        self.seconds.append(info.setup_time + info.update_time + info.solve_time)
        status = info.status
        if status in ("primal infeasible", "primal infeasible inaccurate"):
            raise OSQPInfeasible(status)
        if status in ("dual infeasible", "dual infeasible inaccurate"):
            raise OSQPUnbounded(status)
        if status not in ("solved", "solved inaccurate"):
            raise OSQPFailure(status)
        solution = self.solver.solution
        u = np.array(solution.x)
        # OSQP can report "solved" on stale data (seen with 1.x updates): check against our
        # own matrices.
        values = np.concatenate([rows @ u, u]) if self.box else rows @ u
        # A gross-error check: steps are judged on the exact merit, not on QP accuracy.
        scale = 1.0 + np.abs(np.where(np.abs(lower) < OSQP_INFINITY, lower, 0.0))
        tolerance = (1e-3 + 10.0 * self.settings["eps_rel"]) * scale + 10.0 * self.settings[
            "eps_abs"]
        if np.any(values < lower - tolerance) or np.any(values > upper + tolerance):
            raise OSQPFailure(f"reported '{status}' for a point that violates the QP's "
                                 f"constraints")
        return u, np.array(solution.y)


@lru_cache(maxsize=1)
def thread_controller():
    """threadpoolctl's view of the BLAS libraries loaded (found once: it walks them)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread():
    """A context with one BLAS/OpenMP thread, for the refinement's small matrix products.

    Its products are of a few hundred rows by a few dozen columns; OpenBLAS splits them
    over threads all the same, and on a loaded machine the threads' hand-offs cost more than
    the products (docs/benchmarks-history.md has the measurement). One thread also keeps the sums in
    one order whatever ``OPENBLAS_NUM_THREADS`` says.
    """
    return thread_controller().limit(limits=1)


@lru_cache(maxsize=16)
def sparsity_patterns(p: int, n_rows: int, box: bool) -> tuple:
    """Index arrays (OSQP's integers) of the QP's fixed patterns: P's column pointers (its
    dense upper triangle), A's row indices and column pointers (column j: the distance rows
    0..n_rows-1, then with the box row n_rows + j). Read-only: shared by every instance."""
    height = n_rows + int(box)
    a_rows = np.tile(np.arange(height), p)
    if box:
        a_rows[n_rows::height] = n_rows + np.arange(p)
    arrays = (np.concatenate([[0], np.cumsum(np.arange(1, p + 1))]), a_rows,
              height * np.arange(p + 1))
    arrays = tuple(np.ascontiguousarray(a, dtype=OSQP_INDEX) for a in arrays)
    for array in arrays:
        array.setflags(write=False)
    return arrays


@lru_cache(maxsize=16)
def upper_triangle(p: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a p x p upper triangle in csc storage order: column by column,
    rows 0..j."""
    columns, rows = np.triu_indices(p)[::-1]
    order = np.lexsort((rows, columns))
    return rows[order], columns[order]


class FixedPatternQP:
    """One SCP step's QP: its unconstrained minimiser if that is feasible, else OSQP without
    the trust-region box, then with it if needed.

    The QP is convex, so a minimiser of a relaxation that is feasible for the full QP is a
    minimiser of the full QP. First the relaxation without any row: with P definite (alpha
    or the pull > 0) its minimiser is one Cholesky solve, and where it meets every
    linearised row and the box (most steps of movements that pass clear of the obstacles)
    no OSQP instance is set up or called. It is the exact minimiser, where OSQP's would be
    within its tolerances. Then OSQP without the box: the box is rarely active, and its p
    identity rows make OSQP's KKT system, and so every ADMM iteration, about twice as
    expensive.
    Only if that step leaves the box is the boxed QP solved. Each OSQP variant is its own
    fixed-pattern instance, set up at its first solve.
    """

    def __init__(self, p: int, n_rows: int, *, settings: dict):
        self.p, self.n_rows = p, n_rows
        self.settings = settings
        self.relaxed = PatternedOSQP(p, n_rows, False, settings)
        self.boxed = None    # set up when a step first needs the box
        self.solves = {"unconstrained": 0, "relaxed": 0, "boxed": 0}

    @property
    def seconds(self) -> list:
        """OSQP's own time of every solve so far (both variants)."""
        return self.relaxed.seconds + (self.boxed.seconds if self.boxed is not None else [])

    def solve(self, hessian, gradient, rows, row_lower, delta):
        """The step u; multipliers in ``self.dual`` (rows, then the box). Raises
        OSQPInfeasible or OSQPFailure."""
        p, n_rows = self.p, self.n_rows
        u = unconstrained_minimiser(hessian, gradient)
        if (u is not None and np.max(np.abs(u), initial=0.0) <= delta
                and np.all(rows @ u >= row_lower)):
            self.solves["unconstrained"] += 1
            self.dual = np.zeros(n_rows + p)
            return u
        no_upper = np.full(n_rows, np.inf)
        self.solves["relaxed"] += 1
        try:
            u, y = self.relaxed.solve(hessian, gradient, rows, row_lower, no_upper)
        except OSQPUnbounded:
            # Cannot happen in exact arithmetic (P is definite, or alpha = pull = 0 and the
            # gradient lies in P's range), but the box settles it whatever the rounding.
            u = None
        if u is not None and np.max(np.abs(u), initial=0.0) <= delta:
            self.dual = np.concatenate([y, np.zeros(p)])
            return u
        self.solves["boxed"] += 1
        if self.boxed is None:
            self.boxed = PatternedOSQP(p, n_rows, True, self.settings)
        u, self.dual = self.boxed.solve(hessian, gradient, rows,
                                        np.concatenate([row_lower, np.full(p, -delta)]),
                                        np.concatenate([no_upper, np.full(p, delta)]))
        return u


def unconstrained_minimiser(hessian, gradient):
    """argmin 1/2 u' P u + g' u for a definite P (Cholesky), or None if P is not definite
    (alpha = pull = 0: the Gauss-Newton Gram matrix alone may be singular)."""
    try:
        factor = np.linalg.cholesky(hessian)
    except np.linalg.LinAlgError:
        return None
    # Two triangular solves through LAPACK's general solver on the factors (numpy has no
    # triangular solve; scipy.linalg's import costs a cold start ~0.25 s).
    return -np.linalg.solve(factor.T, np.linalg.solve(factor, gradient))
