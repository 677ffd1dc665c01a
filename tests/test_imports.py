"""The import graph of the four packages, read from their sources with ``ast`` (nothing is imported).

Rules that keep the code readable from the front door down:

- no module imports another in a circle (imports inside functions count: a lazy import is still a
  dependency a reader has to follow);
- inside a package, nothing imports that package's ``api.py``: ``api`` is the front door and sits on top;
- the layers: ``cases`` imports none of the others, ``dem`` and ``fem`` import only ``cases`` (never
  each other, nor ``compare``), and ``compare`` reaches a solver only through ``compare/solvers.py``,
  and there only its ``api``.
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cases", "dem", "fem", "compare")
SOLVERS = ("dem", "fem")
#: the one module of compare that names a solver (the seam)
SEAM = "compare.solvers"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, modules: set[str]) -> set[str]:
    """The modules of ours that ``path`` imports, anywhere in it. ``from pkg import name`` counts as an
    import of ``pkg.name`` where that is a module, else of ``pkg``."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in modules else stem for a in node.names]
        else:
            continue
        for t in targets:
            # `import dem.virtual.bend` names dem.virtual.bend; keep the longest name that is a module of ours
            while t and t not in modules:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def import_graph() -> dict[str, set[str]]:
    files = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    modules = {module_name(p) for p in files}
    return {module_name(p): imports_of(p, modules) for p in files}


def top(module: str) -> str:
    return module.partition(".")[0]


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_the_graph_is_read(graph):
    """The reader finds what it must: the front doors import their calibrations."""
    assert "dem.calibrate" in graph["dem.api"] and "fem.calibrate" in graph["fem.api"]
    assert "cases.catalogue" in graph["cases"]


def test_no_import_circles(graph):
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import circle: {' -> '.join(exc.args[1])}")


@pytest.mark.parametrize("package", PACKAGES)
def test_nothing_below_api_imports_api(graph, package):
    api = f"{package}.api"
    up = sorted(m for m, deps in graph.items() if top(m) == package and api in deps)
    assert up == [], f"{api} is the front door; these modules below it import it: {up}"


def test_layers(graph):
    allowed = {"cases": {"cases"}, "dem": {"cases", "dem"}, "fem": {"cases", "fem"},
               "compare": {"cases", "compare"}}
    wrong = sorted(f"{m} -> {d}" for m, deps in graph.items() for d in deps
                   if top(d) not in allowed[top(m)] and not (m == SEAM and d in {f"{s}.api" for s in SOLVERS}))
    assert wrong == [], (f"imports across layers (cases <- dem, fem <- compare; compare reaches a solver only "
                         f"through {SEAM}, and only its api): {wrong}")


def test_the_seam_names_the_solvers_the_record_allows():
    from cases.result import SOLVERS as RECORD_SOLVERS
    from compare.solvers import SOLVERS
    assert tuple(SOLVERS) == RECORD_SOLVERS


@pytest.mark.parametrize("solver", ("dem", "fem"))
def test_each_solver_api_has_what_the_seam_uses(solver):
    from compare.solvers import SolverApi, solver_api
    api = solver_api(solver)
    wanted = [n for n in dir(SolverApi) if not n.startswith("_")] + list(SolverApi.__annotations__)
    missing = sorted(n for n in set(wanted) if not hasattr(api, n))
    assert missing == [], f"{solver}.api lacks {missing} (compare.solvers.SolverApi)"
