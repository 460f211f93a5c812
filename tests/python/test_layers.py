"""The package's floors: a module imports only from its own floor or the floors below it, and no two
modules import each other, directly or round a loop.

The floors are declared here, once (docs/architecture.md explains them); every import counts, the ones
inside functions and under ``TYPE_CHECKING`` included, because each is a dependency a reader must follow.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "python" / "sgbot"

#: Lowest first. ``sgbot/__init__.py`` and ``sgbot/__main__.py`` stand above them all.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("base",),  # vocabulary, argument checks, atomic files, rigid transforms
    ("native", "_core"),  # the compiled kernels and their Python wrappers
    ("scene",),  # table, boxes, the GoalScene contract
    ("graph",),  # scene graphs: rules, edits, validation, relations, the layout solver
    ("sim",),  # PyBullet: meshes, objects, cameras, scenes, the simulated world
    ("data",),  # the dataset: format, records, generation, the authors' layout
    ("observe",),  # frames -> Observation
    ("imagine",),  # goal graph -> GoalScene: Graph-to-3D, AtlasNet, their training
    ("execute",),  # GoalScene -> moves: matching, checks, policy, executors
    ("pipeline",),  # SGBot: observe -> imagine -> execute
    ("baselines",),  # the other methods of the evaluation
    ("evaluation",),  # metrics, runs and reports
    ("gui",),  # the goal-graph editor: a local web page and its JSON API
    ("cli",),  # the command line
)
TOP = len(FLOORS)


def floor_of(module: str) -> int:
    """The floor index of ``sgbot.<room>...`` (``TOP`` for the package itself)."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("__init__", "__main__"):
        return TOP
    for index, rooms in enumerate(FLOORS):
        if parts[1] in rooms:
            return index
    raise AssertionError(f"{module}: sgbot.{parts[1]} is on no floor; add it to FLOORS in {__file__}")


def module_names(root: Path) -> dict[str, Path]:
    """``{dotted name: file}`` of every module below ``root`` (a package folder named like the package)."""
    names = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int]]:
    """``(imported module, line)`` for each import of the package's own modules in one file."""
    package = name.split(".")[0]
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            # `from a import b` imports module a.b when there is one, else names of a
            targets = [
                f"{source}.{alias.name}"
                if f"{source}.{alias.name}" in modules or alias.name == "_core"
                else source
                for alias in node.names
            ]
        for target in targets:
            if target == package or target.startswith(package + "."):
                while target not in modules and "." in target and not target.endswith("._core"):
                    target = target.rsplit(".", 1)[0]
                found.append((target, node.lineno))
    return found


def upward_imports(root: Path) -> list[str]:
    """One line per import of a higher floor (or of the package itself) from inside it."""
    modules = module_names(root)
    problems = []
    for name, path in modules.items():
        here = floor_of(name)
        for target, line in imports_of(name, path, modules):
            if here == TOP:
                continue
            if floor_of(target) > here:
                problems.append(
                    f"{path.relative_to(root.parent)}:{line}: {name} (floor {FLOORS[here][0]}) "
                    f"imports {target} (floor {'the package' if floor_of(target) == TOP else FLOORS[floor_of(target)][0]})"
                )
    return problems


def import_cycles(root: Path) -> list[list[str]]:
    """The strongly connected groups of more than one module in the import graph (Tarjan)."""
    modules = module_names(root)
    graph = {
        name: sorted({t for t, _ in imports_of(name, path, modules) if t in modules and t != name})
        for name, path in modules.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in graph:
        if v not in index:
            visit(v)
    return groups


def test_no_module_imports_a_higher_floor():
    problems = upward_imports(PACKAGE)
    assert not problems, "imports from a higher floor:\n" + "\n".join(problems)


def test_no_import_cycles():
    cycles = import_cycles(PACKAGE)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_every_room_is_on_a_floor():
    rooms = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    rooms |= {p.stem for p in PACKAGE.glob("*.py") if p.stem not in ("__init__", "__main__")}
    declared = {room for floor in FLOORS for room in floor}
    assert rooms <= declared, f"rooms on no floor: {sorted(rooms - declared)}"


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "sgbot"
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return root


@pytest.mark.parametrize(
    "statement",
    [
        "from sgbot.execute import loop",  # module level
        "def f():\n    from sgbot.execute.loop import go\n",  # function-local
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from sgbot.execute.loop import go\n",
        "def f():\n    from ..execute import loop\n",  # relative
        "import sgbot\n",  # the package itself (everything, lazily)
    ],
)
def test_a_planted_upward_import_is_caught(tmp_path, statement):
    root = _plant(
        tmp_path,
        {
            "__init__.py": "",
            "graph/__init__.py": "",
            "graph/core.py": statement,
            "execute/__init__.py": "",
            "execute/loop.py": "def go(): pass\n",
        },
    )
    problems = upward_imports(root)
    assert len(problems) == 1 and "sgbot.graph.core (floor graph)" in problems[0], problems


def test_a_planted_cycle_is_caught(tmp_path):
    root = _plant(
        tmp_path,
        {
            "__init__.py": "",
            "graph/__init__.py": "",
            "graph/core.py": "def f():\n    from sgbot.graph import io\n",
            "graph/io.py": "from sgbot.graph.core import f\n",
        },
    )
    assert import_cycles(root) == [["sgbot.graph.core", "sgbot.graph.io"]]
    assert upward_imports(root) == []


@pytest.mark.parametrize("package", ["sgbot", "sgbot.graph"])
def test_importing_the_package_loads_nothing_heavy(package):
    """``import sgbot`` and ``import sgbot.graph`` define names only: the compiled core, torch,
    PyBullet and matplotlib load when a name that needs them is first used; ``dir()`` lists the
    lazy names too (``dir(sgbot)`` is exactly ``sgbot.__all__``)."""
    code = (
        f"import sys, {package} as p\n"
        "heavy = [m for m in ('sgbot._core', 'torch', 'pybullet', 'matplotlib') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert set(p.__all__) <= set(dir(p)), sorted(set(p.__all__) - set(dir(p)))\n"
        "assert p.__name__ != 'sgbot' or dir(p) == sorted(p.__all__), dir(p)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(PACKAGE.parent)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
