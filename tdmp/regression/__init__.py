"""Query -> DMP weights: the generalisers' base class and the two regressions of the paper.

:mod:`.base` (:class:`Generaliser`: fit, predict, generate, save), :mod:`.generated` (what
it returns), :mod:`.model_file` (the model file format), :mod:`.kernel` (kernel regression
with the tricube kernel, eq. 9), :mod:`.rbf` (RBF-based locally weighted regression with
leave-one-out hyperparameters, eqs. 10-16) and :mod:`.rbf_casadi` (its CasADi mirror),
:mod:`.orientation` (a pose task's orientation weights), :mod:`.model_executor` (a fitted
model's movement executed online) and :mod:`.evaluation` (collisions and errors over a query
set).
"""
