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


def import_graph() -> dict[str, set[str]]:
    """tdmp module -> the tdmp modules it imports, anywhere in its code (functions too)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = (".".join(base + ([node.module] if node.module else []))
                          if node.level else node.module or "")
                candidates = [target] + [f"{target}.{alias.name}" for alias in node.names]
            elif isinstance(node, ast.Import):
                candidates = [alias.name for alias in node.names]
            else:
                continue
            graph[name] |= {c for c in candidates if c in modules and c != name}
    return graph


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


def test_method_names_have_one_source():
    from tdmp.models import GENERALIZERS
    from tdmp.refine.demonstrations import make_refiner
    from tdmp.util.names import GENERALIZER_NAMES, REFINERS

    assert tuple(GENERALIZERS) == GENERALIZER_NAMES
    assert [make_refiner(name).method for name in REFINERS] == list(REFINERS)


def test_every_public_name_resolves():
    for name in tdmp.__all__:
        assert getattr(tdmp, name) is not None
    assert set(dir(tdmp)) >= set(tdmp.__all__)
