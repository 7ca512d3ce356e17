"""Utilities every layer uses, importing nothing else of tdmp.

:mod:`.validation` (argument checks and :class:`TdmpError`), :mod:`.params` (the estimator
parameter protocol), :mod:`.names` (method names), :mod:`.choices` (rounding-proof argmin and
ties), :mod:`.io` (atomic file writes, npz and query files), :mod:`.grid` (query grids) and
:mod:`.interrupts` (Ctrl-C and SIGTERM inside solver calls).
"""
