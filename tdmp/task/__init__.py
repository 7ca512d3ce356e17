"""The task-oriented fit of eq. 18: RBF network parameters under obstacle constraints.

:mod:`.nlp` (the CasADi NLP solved by IPOPT), :mod:`.strategy` (how the fit is solved: sides,
feasibility, sequential convex steps, restarts) and :mod:`.regression`
(:class:`TaskOrientedRegression`, the estimator).
"""
