"""The package's structure: import cycles, who may ask which controller a scenario uses, private
names that cross module boundaries, and what importing a module may change.

`python tests/test_structure.py` prints every import cycle of the package (module-level and
function-level imports alike: a lazy import is still an arrow between two modules) and every
private name one module takes from another.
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


def from_base(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    """The absolute module a `from ... import` in `module` names (`from ..a import b` → `pkg.a`)."""
    if not node.level:
        return node.module or ""
    parts = module.split(".")
    keep = len(parts) - node.level + (1 if is_package else 0)
    return ".".join(parts[:keep] + ([node.module] if node.module else []))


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
            base = from_base(node, module, is_package)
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


def private_crossings(package: Path = PACKAGE) -> list[str]:
    """`file:line: module._name` for every private name (one leading underscore, not a dunder) that
    a module takes from another module of the package: `from .x import _name`, or `x._name` where
    `x` was imported as a package module. A package's `__init__` may use its own submodules' names
    only through what they make public, like everyone else."""
    modules = module_names(package)
    hits = []
    for module, file in modules.items():
        is_package = file.name == "__init__.py"
        tree = ast.parse(file.read_text(encoding="utf-8"), str(file))
        aliases: dict[str, str] = {}  # local name -> package module it is bound to
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                base = from_base(node, module, is_package)
                if _owner(base, modules) is None:
                    continue
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    if full in modules:
                        aliases[alias.asname or alias.name] = full
                    elif _private(alias.name) and base != module:
                        hits.append(f"{file.relative_to(package.parent)}:{node.lineno}: {base}.{alias.name}")
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name in modules and alias.asname:
                        aliases[alias.asname] = alias.name
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and _private(node.attr)
                    and aliases.get(node.value.id) not in (None, module)):
                hits.append(f"{file.relative_to(package.parent)}:{node.lineno}: {aliases[node.value.id]}.{node.attr}")
    return sorted(set(hits))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_the_private_name_finder_finds_both_forms(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .a import _hidden, shown\n")
    (pkg / "a.py").write_text("_hidden = 1\nshown = 2\n\ndef _own():\n    return _hidden\n")
    (pkg / "b.py").write_text("from . import a\nimport numpy as np\nx = a._own() + a.shown + np._x\n")
    assert private_crossings(pkg) == ["pkg/__init__.py:1: pkg.a._hidden", "pkg/b.py:3: pkg.a._own"]


def test_no_module_takes_a_private_name_of_another():
    assert private_crossings() == []


# What a module's import must leave alone, checked in one fresh interpreter that imports every module
# of the package in turn: os.environ, sys.meta_path / sys.path_hooks, and the attributes of every
# module outside the package that was loaded before (a new submodule attribute is only the import
# system recording a submodule). A module's third-party dependencies are imported before its
# snapshot, so what they do to each other is not blamed on the package.
_SIDE_EFFECTS = r"""
import importlib, json, os, sys, types

THIRD_PARTY = ["numpy", "yaml", "mujoco", "matplotlib", "matplotlib.pyplot", "scipy", "numba", "tqdm",
               "dm_env", "dm_control.mujoco", "dm_control.rl.control", "imageio_ffmpeg", "clarabel", "mediapy",
               "scipy.io"]

def foreign():
    return {n: m for n, m in list(sys.modules.items())
            if isinstance(m, types.ModuleType) and n.split(".")[0] != "mjformation" and n != "__main__"
            and not n.startswith("_cython")}  # Cython's shared runtime module records each fused function

def snapshot():
    attrs = {}
    for name, mod in foreign().items():
        try:
            attrs[name] = {k: id(v) for k, v in list(vars(mod).items()) if not isinstance(v, types.ModuleType)}
        except TypeError:
            pass
    return dict(os.environ), list(sys.meta_path), list(sys.path_hooks), attrs

import string
for dep in THIRD_PARTY:
    try:
        importlib.import_module(dep)
    except Exception:
        pass
found = []
for module in json.loads(sys.argv[1]):
    env, meta, hooks, attrs = snapshot()
    importlib.import_module(module)
    env2, meta2, hooks2, attrs2 = snapshot()
    if env2 != env:
        found.append(f"{module}: os.environ {sorted(set(env) ^ set(env2) | {k for k in env if env2.get(k) != env[k]})}")
    if meta2 != meta or hooks2 != hooks:
        found.append(f"{module}: sys.meta_path / sys.path_hooks")
    for name, before in attrs.items():
        after = attrs2.get(name, {})
        changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k)
                         and not k.startswith("__") and not (k not in before and k not in vars(sys.modules[name])))
        if changed:
            found.append(f"{module}: {name}.{', '.join(changed)}")
print(json.dumps(found))
"""


def import_side_effects(modules: list[str]) -> list[str]:
    """What importing each of `modules` (in turn, in one fresh interpreter) changed outside the package."""
    import json

    env = {k: v for k, v in __import__("os").environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    proc = subprocess.run([sys.executable, "-c", _SIDE_EFFECTS, json.dumps(modules)], capture_output=True,
                          text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_the_side_effect_finder_sees_an_environment_variable_and_a_patched_module(tmp_path, monkeypatch):
    pkg = tmp_path / "mjformation_probe"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "env.py").write_text("import os\nos.environ['PROBE_SET'] = '1'\n")
    (pkg / "patch.py").write_text("import string\nstring.capwords = len\n")
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{__import__('os').pathsep}{ROOT}")
    found = import_side_effects(["mjformation_probe.env", "mjformation_probe.patch"])
    assert found == ["mjformation_probe.env: os.environ ['PROBE_SET']", "mjformation_probe.patch: string.capwords"]


def test_importing_a_module_changes_nothing_outside_the_package():
    modules = [m for m in module_names() if not m.endswith("__main__")]
    assert import_side_effects(modules) == []


if __name__ == "__main__":
    for cycle in cycles(import_graph()):
        print(" <-> ".join(cycle))
    for hit in private_crossings():
        print(hit)
