"""The package's structure: import cycles, and who may ask which controller a scenario uses.

`python tests/test_structure.py` prints every import cycle of the package (module-level and
function-level imports alike: a lazy import is still an arrow between two modules).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mjformation"


def module_names(package: Path = PACKAGE) -> dict[str, Path]:
    """Dotted name → file of every module of the package (`pkg/__init__.py` is `pkg`)."""
    out = {}
    for file in sorted(package.rglob("*.py")):
        parts = list(file.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = file
    return out


def _owner(name: str, modules: dict[str, Path]) -> str | None:
    """The module that `name` (a module, or an object inside one) lives in, within the package."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, file: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules that `module` imports anywhere in its file (top level or in a function).

    `from .a import b` counts as importing `a.b` when that is a module, else `a`. The implicit
    import of a module's parent package (which Python runs first) is not counted: every
    `pkg.__init__` that re-exports from its submodules would otherwise be a cycle."""
    is_package = file.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"), str(file))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = module.split(".")
                keep = len(parts) - node.level + (1 if is_package else 0)
                base = ".".join(parts[:keep] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
        else:
            continue
        for target in targets:
            owner = _owner(target, modules)
            if owner is not None and owner != module:
                found.add(owner)
    return found


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """module → the package modules it imports."""
    modules = module_names(package)
    return {name: imports_of(name, file, modules) for name, file in modules.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


# --- the tests ------------------------------------------------------------------------------------


def test_the_cycle_finder_finds_a_cycle_through_a_lazy_import(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("def f():\n    from .sub.c import g\n")
    (pkg / "sub" / "__init__.py").write_text("from .c import g\n")
    (pkg / "sub" / "c.py").write_text("import pkg.a\n\ndef g():\n    pass\n")
    (pkg / "d.py").write_text("from .sub import c\nfrom pkg import a\n")
    graph = import_graph(pkg)
    assert graph["pkg.sub"] == {"pkg.sub.c"} and graph["pkg.d"] == {"pkg.sub.c", "pkg.a"}
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c"]]


def test_the_package_has_no_import_cycle():
    assert cycles(import_graph()) == []


@pytest.mark.parametrize("module", ["mjformation.sweep", "mjformation.report", "mjformation.table1"])
def test_a_verb_run_as_a_module_does_not_import_the_command_line(module):
    """`python -m mjformation.sweep` and the like parse and run their verb themselves: the command
    line calls them, never the reverse."""
    graph = import_graph()
    reach, todo = set(), [m for m in graph if m == module or m.startswith(module + ".")]
    while todo:
        m = todo.pop()
        if m not in reach:
            reach.add(m)
            todo += graph.get(m, ())
    assert "mjformation.cli" not in reach


@pytest.mark.parametrize("module", sorted(m for m in module_names() if m.startswith("mjformation.controllers")))
def test_each_controller_module_imports_on_its_own(module):
    proc = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def _compared_names(file: Path, names: set[str]) -> list[str]:
    """`x == "lphi"`-like comparisons (==, !=, in, not in) of anything with a controller name."""
    hits = []
    for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Compare):
            for side in (node.left, *node.comparators):
                values = side.elts if isinstance(side, (ast.Tuple, ast.List, ast.Set)) else [side]
                for v in values:
                    if isinstance(v, ast.Constant) and v.value in names:
                        hits.append(f"{file.relative_to(file.parents[1])}:{node.lineno}: {ast.unparse(node)}")
    return hits


# table1.py reproduces the paper's Table 1: its cases ("consensus", "lphi-apart", ...) are the
# rows of that table, which compares the two laws by name
STUDIES = {"table1.py"}


def test_no_module_outside_a_controller_asks_which_controller_it_is():
    from mjformation.controllers import REGISTRY

    names = set(REGISTRY)
    assert {"consensus", "lphi"} <= names
    outside = [f for f in sorted(PACKAGE.rglob("*.py"))
               if "controllers" not in f.relative_to(PACKAGE).parts and f.name not in STUDIES]
    assert [hit for f in outside for hit in _compared_names(f, names)] == []


def test_the_name_finder_finds_a_comparison(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text('if kind == "lphi":\n    pass\nok = name in ("consensus", "x")\nfine = "lphi-apart" == case\n')
    assert [h.split(": ", 1)[1] for h in _compared_names(probe, {"lphi", "consensus"})] == [
        "kind == 'lphi'", "name in ('consensus', 'x')"]


if __name__ == "__main__":
    for cycle in cycles(import_graph()):
        print(" <-> ".join(cycle))
