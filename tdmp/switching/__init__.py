"""Model switching (Algorithm 1): EM over local models.

:mod:`.em` (the E-step's likelihoods and responsibilities, eqs. 21-27, and the EM loop),
:mod:`.selection` (which local model answers a query: the two selection rules) and
:mod:`.model_switching` (:class:`ModelSwitching`, the estimator).
"""
