"""Refinement of the training weights (Algorithm 1, step 1): the QP and its sampling rivals.

:mod:`.demo_cost` (the refinement cost of one demonstration, eq. 19, and its scales),
:mod:`.linearisation` (its rows and Jacobians at a batch of weights), :mod:`.qp` (sequential QPs:
:class:`QPRefinement`), :mod:`.osqp_qp` (OSQP as the QPs use it), :mod:`.pi2` (PI2, PI^BB and
PI^BB-CMA), :mod:`.pi2_settings` (their settings, checked and grouped) and
:mod:`.demonstrations` (refining a problem's demonstrations with either:
:func:`refine_demonstrations`).
"""
