"""What users run: the command line, batch sweeps, the demo, the paper's experiments, plots.

:mod:`.cli` (``tdmp``), :mod:`.sweep` (``tdmp sweep``), :mod:`.demo` (``tdmp demo``),
:mod:`.experiments` (``tdmp experiment``), :mod:`.reporting` (tables) and :mod:`.plotting`
(paper-style figures).
"""
