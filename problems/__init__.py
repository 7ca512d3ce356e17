"""The paper's scenarios as problem files, shipped inside tdmp as ``tdmp.problems``.

Each ``NAME.py`` defines ``problem`` when loaded with :func:`tdmp.load_problem` and regenerates
its demonstrations ``NAME.npz`` when run as a script (``python problems/NAME.py``). Find them
with :func:`tdmp.scenarios.scenario_path`.
"""
