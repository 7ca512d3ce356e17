"""The task-oriented fit of eq. 18: RBF network parameters under obstacle constraints.

:mod:`.nlp` (the CasADi NLP solved by IPOPT) and :mod:`.nlp_settings` (what it is asked),
:mod:`.constrained_query` (a query it constrains), :mod:`.strategy` (how the fit is solved:
sides, feasibility, IPOPT, restarts) and :mod:`.fixed_kernel_scp` (the feasibility phase's
sequential convex steps), :mod:`.fit_frame` and :mod:`.fitting` (one fit, from LWR's start
to the certificate), :mod:`.certificate` and :mod:`.enclosures` (the clearance certificate),
:mod:`.summary` and :mod:`.model_file` (what a fitted model says and stores),
:mod:`.settings` (its settings, checked and grouped) and :mod:`.regression`
(:class:`TaskOrientedRegression`, the estimator).
"""
