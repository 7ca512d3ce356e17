"""The package's structure: imports that only point down, a fast start, names in one place."""

import ast
import subprocess
import sys
from pathlib import Path

import tdmp

PACKAGE = Path(tdmp.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.with_suffix("").relative_to(PACKAGE.parent).parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_modules() -> dict[str, Path]:
    """The package's modules (dotted name -> file), the shipped problem files left out."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {name: path for name, path in modules.items()
            if name != DATA and not name.startswith(DATA + ".")}


def imports(name: str, path: Path):
    """Every import statement of module ``name`` (functions too): (node, the absolute module
    a ``from ... import`` names, or None for a plain ``import``)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[:len(package.split(".")) - node.level + 1]
            yield node, (".".join(base + ([node.module] if node.module else []))
                         if node.level else node.module or "")
        elif isinstance(node, ast.Import):
            yield node, None


def import_graph() -> dict[str, set[str]]:
    """tdmp module -> the tdmp modules it imports, anywhere in its code (functions too)."""
    modules = package_modules()
    graph = {name: set() for name in modules}
    for name, path in modules.items():
        for node, target in imports(name, path):
            candidates = ([alias.name for alias in node.names] if target is None else
                          [target] + [f"{target}.{alias.name}" for alias in node.names])
            graph[name] |= {c for c in candidates if c in modules and c != name}
    return graph


def test_every_tdmp_import_names_a_module_or_a_name_that_exists():
    """An import of a module that does not exist would drop out of the import graph (which
    keeps only edges between modules), so it is caught here, function-level imports too."""
    import importlib

    modules = package_modules()
    missing = []
    for name, path in modules.items():
        for node, target in imports(name, path):
            if target is None:
                missing += [f"{name}:{node.lineno} {alias.name}" for alias in node.names
                            if alias.name.startswith("tdmp.") and alias.name not in modules]
                continue
            if not target.startswith("tdmp"):
                continue
            if target not in modules:
                missing.append(f"{name}:{node.lineno} {target}")
                continue
            module = importlib.import_module(target)
            missing += [f"{name}:{node.lineno} {target}.{alias.name}" for alias in node.names
                        if alias.name != "*" and f"{target}.{alias.name}" not in modules
                        and not hasattr(module, alias.name)]
    assert missing == []
    # and each module imports (the robots extra's modules import pinocchio lazily)
    for name in sorted(modules):
        importlib.import_module(name)


def test_no_import_cycle_among_the_modules():
    graph = import_graph()
    # The package itself (lazy exports) is the root; what it names is below it.
    graph.pop("tdmp")
    for deps in graph.values():
        deps.discard("tdmp")
    visiting, done, cycles = set(), set(), []

    def visit(node, path):
        if node in visiting:
            cycles.append(path[path.index(node):] + [node])
            return
        if node in done:
            return
        visiting.add(node)
        for target in sorted(graph[node]):
            visit(target, path + [node])
        visiting.discard(node)
        done.add(node)

    for node in sorted(graph):
        visit(node, [])
    assert cycles == []


#: The repository (the tests run against an installed tdmp too: its source is not beside it).
REPOSITORY = Path(__file__).resolve().parent.parent
ARCHITECTURE = REPOSITORY / "docs" / "architecture.md"


def documented_rooms() -> dict[str, int]:
    """docs/architecture.md's table of layers: room (a module or subpackage) -> floor."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    table = text.split("<!-- layers: read by tests/test_structure.py -->")[1]
    table = table.split("<!-- end of layers -->")[0]
    rooms = {}
    for line in table.strip().splitlines()[2:]:
        floor, room = (cell.strip() for cell in line.strip("|").split("|")[:2])
        rooms[room.strip("`")] = int(floor)
    return rooms


def room_of(module: str, rooms) -> str | None:
    """The room a module belongs to: the longest documented prefix of its dotted name."""
    matches = [room for room in rooms if module == room or module.startswith(room + ".")]
    return max(matches, key=len) if matches else None


#: Outside the stack: the lazy public names and ``python -m tdmp``.
ENTRANCE = {"tdmp", "tdmp.__main__"}
#: Data, not code of the stack: the shipped problem files, which an install puts inside the
#: package as tdmp.problems (the repository keeps them in problems/).
DATA = "tdmp.problems"


def test_every_module_is_in_one_documented_room():
    rooms = documented_rooms()
    assert sorted(set(rooms.values())) == list(range(1, max(rooms.values()) + 1))
    homeless = [m for m in import_graph() if m not in ENTRANCE and room_of(m, rooms) is None]
    assert homeless == []


def layer_violations(graph: dict[str, set[str]], rooms: dict[str, int]) -> list[str]:
    """Every import of a higher floor or of another room on the same floor."""
    wrong = []
    for module, targets in graph.items():
        if module in ENTRANCE:
            continue
        here = room_of(module, rooms)
        for target in sorted(targets - ENTRANCE):
            there = room_of(target, rooms)
            if there != here and rooms[there] <= rooms[here]:
                wrong.append(f"{module} (floor {rooms[here]}) imports {target} "
                             f"(floor {rooms[there]})")
    return wrong


def test_imports_point_down_the_documented_floors():
    """A module imports its own room or lower floors: never up, never sideways."""
    assert layer_violations(import_graph(), documented_rooms()) == []


def test_the_layer_rule_finds_upward_and_sideways_imports():
    rooms = documented_rooms()
    graph = {"tdmp.util.io": {"tdmp.app.cli", "tdmp.util.validation"},
             "tdmp.regression.rbf": {"tdmp.refine.qp", "tdmp.problem.definition"},
             "tdmp.task.nlp": {"tdmp.task.strategy", "tdmp.dmp"}}
    assert layer_violations(graph, rooms) == [
        "tdmp.util.io (floor 9) imports tdmp.app.cli (floor 1)",
        "tdmp.regression.rbf (floor 5) imports tdmp.refine.qp (floor 5)"]
    # and the real graph's edges are seen, function-level imports included
    assert "tdmp.robots.serial_arm" in import_graph()["tdmp.robots.mesh_check"]


def test_few_modules_at_the_top_and_documented_subpackages():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= 6, top
    subpackages = sorted(p.parent.name for p in PACKAGE.glob("*/__init__.py"))
    assert len(subpackages) >= 5
    for name in subpackages:
        assert ast.get_docstring(ast.parse((PACKAGE / name / "__init__.py").read_text())), name


def test_no_function_over_100_lines():
    long = []
    for path in package_modules().values():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > 100:
                    long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} "
                                f"({lines})")
    assert long == []


def test_no_class_over_400_lines_and_no_module_over_600():
    """Small modules with one job each: a class that does every job itself (model
    switching's did: 1,145 lines) is split into modules with names that say what they do."""
    long = []
    for path in package_modules().values():
        text = path.read_text()
        if len(text.splitlines()) > 600:
            long.append(f"{path.relative_to(PACKAGE)} ({len(text.splitlines())} lines)")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef) and node.end_lineno - node.lineno + 1 > 400:
                long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} class {node.name} "
                            f"({node.end_lineno - node.lineno + 1} lines)")
    assert long == []


def test_the_package_and_help_start_fast():
    """Nothing heavy (casadi, osqp, scipy, matplotlib) is imported by `import tdmp`, by
    `tdmp.DMP`'s module or by the command line's parser."""
    code = ("import sys, tdmp; tdmp.DMP; tdmp.Task; tdmp.TdmpError; from tdmp.app.cli import "
            "build_parser; build_parser(); heavy = [m for m in ('casadi', 'osqp', "
            "'scipy.linalg', 'scipy.optimize', 'matplotlib', 'cvxpy', 'distributed') if m in "
            "sys.modules]; print(heavy)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == "[]"


#: What a KR fit or an LWR fit must not import in a fresh process (issue 31, cold start):
#: the task-oriented fit's and model switching's solvers, and what no fit of theirs needs.
NOT_FOR_KR_OR_LWR = ("casadi", "osqp", "quadprog", "cvxpy", "pinocchio", "scipy.signal",
                     "scipy.linalg", "scipy.sparse", "matplotlib", "tqdm")


def test_a_kr_or_lwr_fit_imports_no_solver_it_does_not_use(tmp_path):
    """``tdmp fit --method kr`` (and generating with its model) in a fresh process imports
    neither scipy nor any solver; ``--method lwr`` at most scipy.optimize (its L-BFGS-B
    polish, where the search needs it)."""
    problem = tdmp.scenarios.scenario_path("irregular")
    (tmp_path / "queries.csv").write_text("0.4\n2.5\n")
    code = ("import sys\nfrom tdmp.app.cli import main\n"
            "assert main(sys.argv[1:5] + ['--out', sys.argv[5]]) == 0\n"
            "if sys.argv[4] == 'kr':\n"
            "    assert main(['generate', sys.argv[1 + 1], sys.argv[5], '--queries', "
            "sys.argv[6], '--out', sys.argv[5] + '.gen.npz']) == 0\n"
            f"print([m for m in {NOT_FOR_KR_OR_LWR!r} if m in sys.modules], "
            "'scipy' in sys.modules)")
    for method in ("kr", "lwr"):
        result = subprocess.run(
            [sys.executable, "-c", code, "fit", str(problem), "--method", method,
             str(tmp_path / f"{method}.npz"), str(tmp_path / "queries.csv")],
            capture_output=True, text=True, check=True)
        heavy, scipy = result.stdout.strip().splitlines()[-1].rsplit(" ", 1)
        assert heavy == "[]", result.stdout
        if method == "kr":
            assert scipy == "False"


def test_method_names_have_one_source():
    from tdmp.models import GENERALISERS
    from tdmp.refine.demonstrations import make_refiner
    from tdmp.util.names import GENERALISER_NAMES, REFINERS

    assert tuple(GENERALISERS) == GENERALISER_NAMES
    assert [GENERALISERS[name].method for name in GENERALISER_NAMES] == list(GENERALISER_NAMES)
    assert [make_refiner(name).method for name in REFINERS] == list(REFINERS)


def test_every_public_name_is_what_its_module_defines():
    """tdmp.X is the object of the module the export table names, defined there (not a
    re-export of a re-export), and the result types users get back are public too."""
    import importlib
    import importlib.metadata

    from tdmp import _EXPORTS

    assert sorted(tdmp.__all__) == tdmp.__all__ and len(set(tdmp.__all__)) == len(tdmp.__all__)
    for name in tdmp.__all__:
        value = getattr(tdmp, name)
        if name in _EXPORTS:
            module = importlib.import_module(f"tdmp.{_EXPORTS[name]}")
            assert value is getattr(module, name)
            assert getattr(value, "__module__", module.__name__) == module.__name__, name
    assert set(dir(tdmp)) >= set(tdmp.__all__)
    # what fit, refine and EM return
    returned = {"Generated", "Prediction", "RefinementResult", "EMResult", "Arrival"}
    assert returned <= set(tdmp.__all__)
    assert tdmp.__version__ == importlib.metadata.version("tdmp")


def test_type_checkers_see_every_public_name_where_it_is_defined():
    """tdmp's TYPE_CHECKING block imports exactly the lazy exports (and public submodules),
    each from the module the export table names, as re-exports (``X as X``), so that an
    editor or a type checker resolves ``tdmp.Task`` to tdmp.problem.task.Task."""
    from tdmp import _EXPORTS, _SUBMODULES

    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    block = next(node for node in tree.body if isinstance(node, ast.If)
                 and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING")
    seen = {}
    for node in block.body:
        assert isinstance(node, ast.ImportFrom) and node.level == 1, ast.unparse(node)
        for alias in node.names:
            assert alias.asname == alias.name, f"{alias.name}: not marked as a re-export"
            assert alias.name not in seen, f"{alias.name} imported twice"
            seen[alias.name] = ".".join(filter(None, [node.module, alias.name]))
    expected = {name: f"{module}.{name}" for name, module in _EXPORTS.items()}
    expected |= {name: where for name, where in _SUBMODULES.items()}
    assert seen == expected


def test_every_subpackage_is_in_the_wheel():
    """pyproject.toml lists its packages: a new subpackage missing there would be left out
    of a plain (non-editable) install."""
    try:
        import tomllib
    except ModuleNotFoundError:   # Python 3.10
        import tomli as tomllib

    pyproject = REPOSITORY / "pyproject.toml"
    listed = set(tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["packages"])
    found = {_module_name(p) for p in PACKAGE.rglob("__init__.py")} - {DATA}
    assert found <= listed, sorted(found - listed)


#: Underscore names of other libraries' objects that tdmp reads, and why.
FOREIGN_PRIVATE = {
    ("tdmp/app/sweep.py", "_pool"): "multiprocessing.Pool lists its worker processes only "
                                    "there, and a worker that died shows only as a new pid",
}


def private_reaches(path: Path, relative: str | None = None) -> list[str]:
    """Where module ``path`` uses another module's underscore names: a ``from ... import
    _name`` of a tdmp module, or ``x._name`` for a ``_name`` that this module does not
    define itself (``self``, ``cls`` and ``super()`` are always its own)."""
    tree = ast.parse(path.read_text())
    own = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            own.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            own.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            own.add(node.value)      # object.__setattr__(self, "_name", ...) in a frozen class
    found = []
    relative = relative or path.relative_to(PACKAGE.parent).as_posix()

    def private(name: str) -> bool:
        return name.startswith("_") and not name.startswith("__")

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level or (node.module or "").startswith("tdmp"):
                found += [f"{relative}:{node.lineno} imports {a.name}" for a in node.names
                          if private(a.name)]
        elif isinstance(node, ast.Attribute) and private(node.attr):
            base = node.value
            if isinstance(base, ast.Name) and base.id in ("self", "cls"):
                continue
            if (isinstance(base, ast.Call) and isinstance(base.func, ast.Name)
                    and base.func.id == "super"):
                continue
            if node.attr in own or (relative, node.attr) in FOREIGN_PRIVATE:
                continue
            found.append(f"{relative}:{node.lineno} reads {ast.unparse(base)}.{node.attr}")
    return found


def test_no_module_reaches_into_another_modules_underscore_names():
    """What one module offers another is public and documented (the estimator protocol of
    tdmp.regression.base.Generaliser: fit_targets, predict_targets, fitted_arrays,
    fitted_info, restore_fitted, check_restored; the DMP's tau_for, movement_arrays, ...)."""
    found = [line for path in sorted(PACKAGE.rglob("*.py")) for line in private_reaches(path)]
    assert found == []


def test_the_private_name_rule_finds_a_reach(tmp_path):
    module = tmp_path / "probe.py"
    module.write_text("from .rbf import _farthest_point_centers\n\n\n"
                      "def f(model):\n    return model._hidden, model._own\n\n\n"
                      "def _own():\n    pass\n")
    assert [line.split(" ", 1)[1] for line in private_reaches(module, "probe.py")] == [
        "imports _farthest_point_centers", "reads model._hidden"]
