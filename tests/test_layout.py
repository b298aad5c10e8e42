"""The dependency rule of README.md's layout, read from the imports of every module (lazy ones included):

    common  <-  envs  <-  evaluation
                envs  <-  teacher  <-  {student, peers}
    {evaluation, teacher, student, peers}  <-  pipeline  <-  train.py

and no module imports, directly or through others, a module that imports it back.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
ALLOWED = {  # package -> the project packages it may import
    "common": set(),
    "envs": {"common"},
    "evaluation": {"common", "envs"},
    "teacher": {"common", "envs"},
    "student": {"common", "envs", "teacher"},
    "peers": {"common", "envs", "teacher"},
    "pipeline": {"common", "envs", "evaluation", "teacher", "student", "peers"},
    "train": {"common", "envs", "evaluation", "teacher", "student", "peers", "pipeline"},
}


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, pathlib.Path]:
    found = {"train": ROOT / "train.py"}
    for package in ALLOWED:
        if package != "train":
            found.update({module_name(p): p for p in (ROOT / package).rglob("*.py")})
    return found


def imports(path: pathlib.Path, known: set[str]) -> set[str]:
    """The project modules `path` imports anywhere in its body (`from pkg import name` counts as pkg.name when
    that is a module, else as pkg)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] in ALLOWED}
        elif (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.level == 0
            and node.module.split(".")[0] in ALLOWED
        ):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in known else node.module)
    return out


GRAPH = {name: imports(path, set(modules())) for name, path in modules().items()}


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_each_package_imports_only_the_layers_below_it(package: str) -> None:
    bad = {
        f"{name} imports {dep}"
        for name, deps in GRAPH.items()
        if name.split(".")[0] == package
        for dep in deps
        if dep.split(".")[0] not in ALLOWED[package] | {package}
    }
    assert not bad, sorted(bad)


def test_no_import_circles() -> None:
    """Depth-first search for a back edge in the module graph; the circle found is named."""
    state: dict[str, str] = {}  # "open" while on the stack, "done" after

    def visit(node: str, stack: list[str]) -> list[str] | None:
        state[node] = "open"
        for dep in sorted(GRAPH.get(node, ())):
            if state.get(dep) == "open":
                return stack[stack.index(dep) :] + [dep]
            if dep not in state and (circle := visit(dep, [*stack, dep])):
                return circle
        state[node] = "done"
        return None

    for start in sorted(GRAPH):
        if start not in state and (circle := visit(start, [start])):
            pytest.fail("import circle: " + " -> ".join(circle))


def test_the_rule_sees_the_imports() -> None:
    """The graph is not empty by accident: known edges of the code are in it."""
    assert "envs.config" in GRAPH["envs.go1_env"] and "common.checkpoint" in GRAPH["teacher.checkpoint"]
    assert "teacher" in GRAPH["student.dagger"] and "evaluation.run" in GRAPH["pipeline.demo"]
