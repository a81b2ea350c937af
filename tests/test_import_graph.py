"""The package's import graph has no cycle, counting the imports inside functions too, and an import
inside a function is there only to keep a heavy or optional dependency lazy, with a comment that
says so (``# lazy: ...`` on its line or the line above)."""

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _package_dirs() -> dict[str, Path]:
    """Package name -> folder, from pyproject's package-dir (the layout is not the import names)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    roots = {name: ROOT / folder for name, folder in config["package-dir"].items()}
    packages = {}
    for name in config["packages"]:
        parent = max((root for root in roots if name == root or name.startswith(root + ".")), key=len)
        packages[name] = roots[parent].joinpath(*name[len(parent):].split(".")[1:])
    return packages


def _modules() -> dict[str, Path]:
    modules = {}
    for package, folder in _package_dirs().items():
        for file in folder.glob("*.py"):
            modules[package if file.stem == "__init__" else f"{package}.{file.stem}"] = file
    return modules


MODULES = _modules()


def _imports(name: str, tree: ast.Module):
    """(node, imported module names) for every import statement of a module, wherever it is."""
    package = name if MODULES[name].stem == "__init__" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield node, [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            # `from package import module` imports the module; `from module import name` the module
            yield node, [f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base for alias in node.names]


def _graph() -> dict[str, set]:
    graph = {}
    for name, file in MODULES.items():
        targets = set()
        for _, imported in _imports(name, ast.parse(file.read_text())):
            for target in imported:
                # the nearest module of ours that the name is, or is inside of
                while target and target not in MODULES:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    targets.add(target)
        graph[name] = targets
    return graph


def _cycles(graph: dict[str, set]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, components = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in sorted(graph[node]):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return components


def test_the_graph_covers_the_core_and_the_drake_layer():
    assert {"fml_drake.learning", "fml_drake.systems.check.whole_arm", "fml_drake.systems.runs.loop",
            "fml_drake.models"} <= set(MODULES)
    graph = _graph()
    assert "fml_drake.systems.station.diagram" in graph["fml_drake.systems.runs.pipeline"]
    # an import inside a function is an edge too
    assert "fml_drake.systems.playback.figures" in graph["fml_drake.systems.runs.experiments"]


def test_no_import_cycle_anywhere():
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_a_cycle_through_a_function_local_import():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def _said_lazy(lines: list[str], i: int) -> bool:
    """Whether line ``i`` (an import) or the block of imports and comments right above it says ``# lazy:``."""
    while i >= 0:
        line = lines[i].strip()
        if "# lazy:" in line:
            return True
        if not line.startswith(("import ", "from ", "#")) or (i < len(lines) and not line):
            return False
        i -= 1
    return False


def _local_imports_without_a_reason():
    missing = []
    for name, file in MODULES.items():
        lines = file.read_text().splitlines()
        tree = ast.parse(file.read_text())
        for function in ast.walk(tree):
            if not isinstance(function, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(function):
                if isinstance(node, (ast.Import, ast.ImportFrom)) and not _said_lazy(lines, node.lineno - 1):
                    missing.append(f"{file.relative_to(ROOT)}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    return sorted(set(missing))


def test_an_import_inside_a_function_says_why_it_is_lazy():
    assert _local_imports_without_a_reason() == []

