"""The package's layers: each subpackage imports only those below it (or itself), nothing in
the library imports the command line, the experiments or the tests, and no modules import
each other in a circle."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "physarum_jax"
# Lower layers first; a module may import its own layer and those below it.
LAYERS = {"errors": 0, "io": 0, "spec": 0, "digest": 0, "_exports": 0, "model": 1, "testing": 2, "runs": 2,
          "stats": 3, "flow": 3, "planner": 4, "studies": 4, "cli": 5}


def module_name(path):
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(path):
    """Every physarum_jax module a file imports (module level and inside functions), and every
    top-level name outside the package it imports."""
    name = module_name(path)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out, outside = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("physarum_jax"):
                out.add(target)
                # "from .pkg import module" names modules too
                out.update(f"{target}.{a.name}" for a in node.names
                           if (PKG.parent / (target.replace(".", "/") + f"/{a.name}.py")).exists())
            else:
                outside.add(target.split(".")[0])
        elif isinstance(node, ast.Import):
            for a in node.names:
                (out if a.name.startswith("physarum_jax") else outside).add(a.name if a.name.startswith(
                    "physarum_jax") else a.name.split(".")[0])
    return out, outside


def layer(module):
    parts = module.split(".")
    return LAYERS[parts[1]] if len(parts) > 1 else -1


FILES = sorted(PKG.rglob("*.py"))


def test_every_module_has_a_layer():
    assert {module_name(f).split(".")[1] for f in FILES if module_name(f) != "physarum_jax"} <= set(LAYERS)


@pytest.mark.parametrize("path", FILES, ids=lambda p: module_name(p))
def test_imports_run_down_the_layers(path):
    me = module_name(path)
    inside, outside = imports(path)
    assert not outside & {"experiments", "tests", "conftest", "planner", "tables"}, outside
    if me == "physarum_jax":
        return   # the curated namespace re-exports every layer
    up = [t for t in inside if layer(t) > layer(me) and t != "physarum_jax"]
    assert not up, f"{me} imports the higher layer(s) {up}"
    if not me.startswith("physarum_jax.cli"):
        assert not [t for t in inside if t.startswith("physarum_jax.cli")], me


def test_no_import_circle():
    graph = {module_name(f): {t for t in imports(f)[0] if t != "physarum_jax"} for f in FILES}
    graph = {m: {t for t in ts if t in graph and t != m and not m.startswith(t + ".")} for m, ts in graph.items()}
    done, path = set(), []

    def visit(m):
        if m in path:
            raise AssertionError(f"import circle: {' -> '.join(path[path.index(m):] + [m])}")
        if m in done:
            return
        path.append(m)
        for t in graph[m]:
            visit(t)
        path.pop()
        done.add(m)
    for m in graph:
        visit(m)


def test_every_package_folder_is_a_tracked_package():
    """Each subpackage has an ``__init__.py`` that git tracks (an ignore rule once hid one, so a
    clean clone got a namespace package without its public names)."""
    import subprocess
    folders = sorted({p.parent for p in PKG.rglob("*.py") if "__pycache__" not in p.parts})
    for folder in folders:
        init = folder / "__init__.py"
        assert init.exists(), f"{folder} has no __init__.py"
        ignored = subprocess.run(["git", "check-ignore", "-q", str(init)], cwd=PKG.parent, capture_output=True)
        assert ignored.returncode != 0, f"{init} is ignored by git"
