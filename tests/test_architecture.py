"""The package's layering rule, enforced: belief never imports truth (docs/design.md §4).

Every ``import`` is counted wherever it appears — module level, inside a function, under
``if TYPE_CHECKING:`` — because each one ties the two modules together.

Layers, lowest first; a folder may import itself and the folders to its left only::

    errors  <  files  <  model  <  control  <  sim  <  viz  <  study  <  ros2  <  cli

* ``model/`` (poses, the robot's geometry, kinematics, statics, tensions) imports only itself;
* ``control/`` (belief: the controller, its tasks, laws, monitor, planner) imports ``model/``;
* ``sim/`` (truth: plants, sensors, surfaces, faults, the loop) may call the controller;
* ``viz/`` draws a run from a scene description and a log, without the study tools;
* ``study/`` builds, runs and reports experiments.

The package's ``__init__`` (lazy exports) may name anything.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "cdprfollow"

LAYERS = ("errors", "files", "model", "control", "sim", "viz", "study", "ros2", "cli")


def _module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["cdprfollow", *parts])


def _imports(path: Path, root: Path) -> set[str]:
    """Every cdprfollow module ``path`` imports, anywhere in its body (absolute or relative)."""
    name = _module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "cdprfollow")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.split(".")[0] != "cdprfollow":
                continue
            found.add(module)
            # ``from cdprfollow.pkg import mod`` imports the submodule mod when there is one
            for alias in node.names:
                sub = root.joinpath(*module.split(".")[1:], alias.name)
                if sub.with_suffix(".py").exists() or (sub / "__init__.py").exists():
                    found.add(f"{module}.{alias.name}")
    return found


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module → the cdprfollow modules it imports."""
    return {_module_name(p, root): _imports(p, root) for p in sorted(root.rglob("*.py"))}


def layer_violations(root: Path = PACKAGE) -> list[str]:
    """``"a imports b"`` for every import that goes up (or sideways across) the layers."""
    bad = []
    for module, imported in import_graph(root).items():
        layer = _layer(module)
        if layer == "__init__":
            continue
        rank = LAYERS.index(layer)
        for target in sorted(imported):
            other = _layer(target)
            if other == "__init__":
                # ``from cdprfollow import __version__`` is fine; a lazy export is not
                continue
            if other != layer and LAYERS.index(other) > rank:
                bad.append(f"{module} imports {target}")
            if layer == "model" and other not in ("model", "errors"):
                bad.append(f"{module} imports {target}")
    return bad


def import_cycles(root: Path = PACKAGE) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    graph = import_graph(root)
    # a package's __init__ importing its own submodules is not a cycle of concepts
    edges = {m: {t for t in ts if t in graph and not m == t and not (
        t.startswith(m + ".") and root.joinpath(*m.split(".")[1:], "__init__.py").exists())}
        for m, ts in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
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
                cycles.append(sorted(component))

    for v in edges:
        if v not in index:
            visit(v)
    return cycles


def test_every_folder_is_a_layer() -> None:
    folders = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert folders <= set(LAYERS), f"folders without a layer: {folders - set(LAYERS)}"


def test_no_import_goes_up_the_layers() -> None:
    assert layer_violations() == []


def test_no_import_cycles() -> None:
    assert import_cycles() == []


def test_model_imports_only_itself() -> None:
    graph = import_graph()
    for module, imported in graph.items():
        if _layer(module) == "model":
            assert {_layer(t) for t in imported} <= {"model", "errors"}, module


@pytest.mark.parametrize("where,line", [
    ("control/controller.py", "from cdprfollow.sim.world import simulate"),
    ("control/tasks.py", "    if TYPE_CHECKING:\n        from cdprfollow.sim import surfaces"),
    ("control/monitoring.py", "def _leak():\n    import cdprfollow.study.log\n"),
    ("model/cdpr.py", "def _leak():\n    from cdprfollow.control import laws\n"),
    ("sim/world.py", "def _leak():\n    from cdprfollow.study import log\n"),
])
def test_the_rule_catches_a_deliberately_bad_import(tmp_path: Path, where: str,
                                                    line: str) -> None:
    """The checker itself: a bad import added anywhere in a module is found."""
    root = tmp_path / "cdprfollow"
    shutil.copytree(PACKAGE, root, ignore=shutil.ignore_patterns("__pycache__"))
    target = root / where
    target.write_text(target.read_text(encoding="utf-8") + "\n\n" + line + "\n",
                      encoding="utf-8")
    assert any(v.startswith(_module_name(target, root) + " imports")
               for v in layer_violations(root))


def test_a_cycle_is_caught(tmp_path: Path) -> None:
    root = tmp_path / "cdprfollow"
    shutil.copytree(PACKAGE, root, ignore=shutil.ignore_patterns("__pycache__"))
    target = root / "model" / "cdpr.py"  # model.robots imports model.cdpr
    target.write_text(target.read_text(encoding="utf-8")
                      + "\n\ndef _leak():\n    from cdprfollow.model import robots\n",
                      encoding="utf-8")
    assert any("cdprfollow.model.cdpr" in c for c in import_cycles(root))
