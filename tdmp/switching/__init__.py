"""Model switching (Algorithm 1): EM over local models.

:mod:`.em` (the E-step's likelihoods and responsibilities, eqs. 21-27, and the EM loop),
:mod:`.scoring` (eq. 23's cost of a sample under a model), :mod:`.cells` (the query boxes the
local models are fitted and checked on), :mod:`.local_fits` (each group's LWR and task model,
fitted once per fit), :mod:`.fitting` (one fit from refinement to the final models),
:mod:`.selection` (which local model answers a query: the two selection rules),
:mod:`.verification` (the domain-wide grid check, the cells' certificates),
:mod:`.settings` (every setting, checked and grouped), :mod:`.local_settings` and
:mod:`.model_file` (the local models' settings, the model file) and
:mod:`.model_switching` (:class:`ModelSwitching`, the estimator).
"""
