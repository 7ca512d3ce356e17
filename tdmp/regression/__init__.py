"""Query -> DMP weights: the generalizers' base class and the two regressions of the paper.

:mod:`.base` (:class:`Generalizer`: fit, predict, generate, save), :mod:`.kernel` (kernel
regression with the tricube kernel, eq. 9), :mod:`.rbf` (RBF-based locally weighted
regression with leave-one-out hyperparameters, eqs. 10-16) and :mod:`.evaluation` (collisions
and errors over a query set).
"""
