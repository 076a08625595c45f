"""The package's layers, read from its import graph (ast only: nothing is imported).

A module may import from its own layer and from the layers below it, never from a layer above, and the
graph of modules has no cycle. The order is written once, here."""

from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tecvp_jax")

# Lowest first. "base" is the package's own top-level helpers that everything may import (_xla, _quiet, the package
# itself for its XLA flags and __version__); "top" is the command line and the package's public API.
LAYERS = ["base", "model", "control", "sim", "store", "report", "tuning", "identify", "perf", "top"]
TOP_LEVEL = {"tecvp_jax._xla": "base", "tecvp_jax._errors": "base", "tecvp_jax._files": "base", "tecvp_jax._quiet": "base", "tecvp_jax._fields": "base", "tecvp_jax.cli": "top", "tecvp_jax.testing": "top"}


def module_name(path: str) -> str:
    rel = os.path.relpath(path, os.path.dirname(ROOT))[:-3].replace(os.sep, ".")
    return rel[: -len(".__init__")] if rel.endswith(".__init__") else rel


def layer_of(module: str) -> str:
    if module in TOP_LEVEL:
        return TOP_LEVEL[module]
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in LAYERS:
        return parts[1]
    if module == "tecvp_jax":
        return "top"
    raise AssertionError(f"{module} is in no layer: put it in a sub-package or add it to TOP_LEVEL")


def package_modules() -> dict[str, str]:
    found = {}
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if not d.startswith((".", "__"))]
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                found[module_name(path)] = path
    return found


def imports_of(path: str, modules: dict[str, str]) -> set[str]:
    """Modules of this package that ``path`` imports, anywhere in it (function-level imports included)."""
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name in modules:
                out.add(name)
    return out


def import_graph() -> dict[str, set[str]]:
    modules = package_modules()
    graph = {}
    for name, path in modules.items():
        deps = imports_of(path, modules)
        # "from tecvp_jax import _xla" names the package only to reach the module: not an import of its API
        if "tecvp_jax" in deps and name != "tecvp_jax":
            tree = ast.parse(open(path, encoding="utf-8").read())
            api = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module == "tecvp_jax"
                   for a in n.names if f"tecvp_jax.{a.name}" not in modules and a.name != "__version__"}
            if not api:
                deps.discard("tecvp_jax")
        graph[name] = deps - {name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == "open":
                return stack[stack.index(dep):] + [dep]
            if dep not in state:
                found = visit(dep)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_every_module_has_a_layer_and_imports_only_downward():
    graph = import_graph()
    upward = []
    for module, deps in sorted(graph.items()):
        rank = LAYERS.index(layer_of(module))
        for dep in sorted(deps):
            if LAYERS.index(layer_of(dep)) > rank:
                upward.append(f"{module} ({layer_of(module)}) imports {dep} ({layer_of(dep)})")
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


def test_every_module_is_named_by_its_package_docstring_and_the_readme():
    """A reader finds every module: each sub-package's ``__init__`` docstring names each of its modules
    (as ``name``), and the README's "Where things are" table names each module's file."""
    readme = open(os.path.join(os.path.dirname(ROOT), "README.md"), encoding="utf-8").read()
    table = readme.split("## Where things are", 1)[1].split("\n## ", 1)[0]
    missing = []
    for module, path in sorted(package_modules().items()):
        if path.endswith("__init__.py"):
            continue
        parts = module.split(".")
        if f"{parts[-1]}.py`" not in table:
            missing.append(f"{module}: not in README.md's Where things are")
        if len(parts) == 3:
            init = os.path.join(ROOT, parts[1], "__init__.py")
            if f"``{parts[2]}``" not in (ast.get_docstring(ast.parse(open(init, encoding="utf-8").read())) or ""):
                missing.append(f"{module}: not named in tecvp_jax/{parts[1]}/__init__.py")
    assert not missing, "\n".join(missing)


def test_the_import_graph_has_no_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("case", ["upward", "cycle"])
def test_the_checks_catch_what_they_are_for(case):
    """The two checks on a made-up graph: an upward import and a cycle are found."""
    if case == "cycle":
        assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
        assert find_cycle({"a": {"b"}, "b": set()}) is None
    else:
        assert LAYERS.index(layer_of("tecvp_jax.tuning.sweep")) > LAYERS.index(layer_of("tecvp_jax.model.robot"))
        with pytest.raises(AssertionError):
            layer_of("tecvp_jax.stray_module")
