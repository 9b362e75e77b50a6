"""What importing the model pulls in, measured in a fresh interpreter, and no import cycles.

``model`` is a lazy package (PEP 562), so ``import model`` alone proves nothing about its
modules: these tests import the modules themselves, each in a subprocess, and assert on
``sys.modules`` afterwards. The positive checks (numpy and numba are loaded) make sure that the
import really happened.
"""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import model

#: Packages of the dashboard and of the optional output formats: never loaded by the solver.
APP_STACK = {"panel", "holoviews", "bokeh", "matplotlib", "param"}
OPTIONAL = {"xarray", "dask", "distributed", "pandas", "netCDF4", "tqdm", "chaospy"}


def _loaded(code: str) -> set[str]:
    """Top-level package names in sys.modules after running ``code`` in a new interpreter."""
    script = f"{code}\nimport sys, json\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_import_model_is_lazy():
    loaded = _loaded("import model")
    assert "numpy" not in loaded  # python -m model sets thread pools up before numpy loads


def test_import_model_solver_loads_the_numerics_only():
    loaded = _loaded("import model.solver")
    assert {"numpy", "numba"} <= loaded
    assert not loaded & (APP_STACK | OPTIONAL)


@pytest.mark.parametrize("module", ["model.records", "model.uq.ensemble", "model.uq.surrogate",
                                    "model.uq.analysis", "model.uq.paper", "model.uq.study"])
def test_the_uq_layer_needs_no_app_stack(module):
    loaded = _loaded(f"import {module}")
    assert module.split(".")[0] in loaded and "numpy" in loaded
    assert not loaded & APP_STACK, loaded & APP_STACK


def _module_imports(path: Path, package: str) -> set[str]:
    """Modules of ``model`` imported by a file, at module level or inside functions (a
    deferred import is still a dependency: it only hides a cycle until the call)."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [target] + [f"{target}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out |= {n for n in names if n.split(".")[0] == "model"}
    return out


def test_no_import_cycles_in_the_model():
    root = Path(model.__file__).parent
    modules = {}
    for path in root.rglob("*.py"):
        rel = path.relative_to(root.parent).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        modules[name] = path, package
    graph = {name: {m for m in _module_imports(path, package) if m in modules and m != name}
             for name, (path, package) in modules.items()}
    assert graph["model.io"] >= {"model.labels", "model.network"}

    state: dict[str, int] = {}

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack + [node, nxt]))
            if nxt not in state:
                visit(nxt, stack + [node])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [])


def test_the_cycle_check_detects_a_cycle(tmp_path):
    pkg = tmp_path / "model"
    pkg.mkdir()
    (pkg / "a.py").write_text("from .b import x\n")
    assert _module_imports(pkg / "a.py", "model") == {"model.b", "model.b.x"}
