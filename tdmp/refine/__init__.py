"""Refinement of the training weights (Algorithm 1, step 1): the QP and its sampling rivals.

:mod:`.cost` (the refinement cost and its linearisation), :mod:`.qp` (sequential QPs in OSQP:
:class:`QPRefinement`), :mod:`.pi2` (PI2, PI^BB and PI^BB-CMA) and :mod:`.demonstrations`
(refining a problem's demonstrations with either: :func:`refine_demonstrations`).
"""
