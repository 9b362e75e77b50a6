"""The package as shipped: declared dependencies, package lists, license, no machine paths.

The install itself (a wheel in a fresh virtual environment) is tested in
``tests/test_wheel.py``.
"""

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PROJECT = PYPROJECT["project"]

#: Import name -> distribution name, where they differ.
DISTRIBUTION = {"distributed": "dask", "PIL": "pillow", "yaml": "pyyaml"}


def _requirement_names(requirements) -> set[str]:
    return {re.split(r"[\[<>=!~; ]", r, maxsplit=1)[0].lower() for r in requirements}


def _third_party_imports(*folders: str) -> dict[str, set[str]]:
    """Top-level imported names (deferred imports included) -> files, outside the stdlib."""
    found: dict[str, set[str]] = {}
    for folder in folders:
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split(".")[0]
                    local = (path.parent / f"{top}.py").exists()  # a sibling script's module
                    if top not in sys.stdlib_module_names and not local and top not in (
                            "model", "app", "conftest"):
                        found.setdefault(DISTRIBUTION.get(top, top).lower(), set()).add(
                            str(path.relative_to(ROOT)))
    return found


def _extra(name: str) -> set[str]:
    return _requirement_names(PROJECT["optional-dependencies"][name])


def test_every_imported_package_is_declared():
    core = _requirement_names(PROJECT["dependencies"])
    # the study figures, and the calibration's (written when the figures extra is there)
    figures = {"model/uq/figures.py", "model/uq/calibrate.py"}
    for dist, files in _third_party_imports("model").items():
        allowed = core | (_extra("figures") if files <= figures else set())
        assert dist in allowed, f"{dist} (imported by {sorted(files)}) is not declared"
    for dist, files in _third_party_imports("app").items():
        assert dist in core | _extra("app"), f"{dist} ({sorted(files)}) is not in [app]"
    test = core | _extra("app") | _extra("figures") | _extra("test")
    for dist, files in _third_party_imports("tests", "benchmarks", "scripts").items():
        assert dist in test, f"{dist} ({sorted(files)}) is not in [test]"
    # the GUI stack is not a dependency of the solver
    assert not core & {"panel", "holoviews", "bokeh", "param", "matplotlib", "pandas"}
    assert "pulmo-uq" in _extra("test")  # [test] pulls in [app] and [figures]


def test_packages_and_package_data_are_complete():
    setuptools = PYPROJECT["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    code = {".".join(p.parent.relative_to(ROOT).parts)
            for top in ("model", "app") for p in (ROOT / top).rglob("__init__.py")}
    assert code <= listed, code - listed
    assert setuptools["package-dir"] == {"model.assets": "assets"}
    # asset folders with importable names are packages (setuptools warns otherwise)
    data = {"model.assets." + ".".join(p.relative_to(ROOT / "assets").parts)
            for p in (ROOT / "assets").rglob("*") if p.is_dir() and p.name.isidentifier()
            and all(part.isidentifier() for part in p.relative_to(ROOT / "assets").parts)}
    assert data | {"model.assets"} <= listed, data - listed


def test_license_is_an_spdx_expression_with_its_file():
    assert PROJECT["license"] == "MIT"
    assert PROJECT["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


#: Absolute paths of a machine: POSIX home/work/temp folders and Windows drives.
MACHINE_PATH = re.compile(r"(?<![\w.])(/(?:home|root|Users|work|tmp|private|mnt)/[\w.-]+"
                          r"|[A-Za-z]:\\\\[\w.-]+)")


def tracked_text_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
        files = [ROOT / f for f in out.split("\0") if f]
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    text = []
    for path in files:
        if not path.is_file():
            continue
        head = path.read_bytes()[:8192]
        if b"\0" not in head:
            text.append(path)
    return text


#: Files that name machine paths on purpose: the checks themselves.
PATH_CHECKS = {"tests/unit/test_packaging.py", "tests/uq/test_surrogate.py",
               "tests/uq/test_shipped_accurate.py"}


def test_no_machine_paths_in_tracked_files():
    bad = []
    for path in tracked_text_files():
        rel = str(path.relative_to(ROOT))
        if rel in PATH_CHECKS:
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if MACHINE_PATH.search(line):
                bad.append(f"{rel}:{n}: {line.strip()[:100]}")
    assert not bad, "\n".join(bad)


def test_the_machine_path_pattern():
    assert MACHINE_PATH.search('"store": "/work/main/runs/x"')
    assert MACHINE_PATH.search(r"C:\\Users\\me")
    assert not MACHINE_PATH.search("runs/corrected and dyn/cm^2 and mL/s")
