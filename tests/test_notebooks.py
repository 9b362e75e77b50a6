"""Execute the notebooks at their quick size (nbclient, the venv's python3 kernel).

Run alone with ``pytest -m notebook``. The committed notebooks carry no outputs (they are
stripped before commit); the executed copy stays in memory.
"""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"

#: Notebooks executed here, with their per-cell time limit [s].
EXECUTED = {"paper_reproduction.ipynb": 300, "calibration.ipynb": 300}

pytestmark = pytest.mark.notebook


def _quick(nb) -> None:
    """Force the quick size whatever the committed parameters cell says."""
    for cell in nb.cells:
        if cell.cell_type == "code" and "parameters" in cell.metadata.get("tags", []):
            cell.source = "QUICK = True"
            return
    raise AssertionError("the notebook has no cell tagged 'parameters' (QUICK = ...)")


#: Executed only with ``-m slow``: the calibration walk-through (its steps are the default
#: run's tests/uq/test_calibrate.py, solver-made case included) and the paper reproduction
#: (60-90 s; its figures, table and claims are the default run's tests/uq/test_figures.py,
#: test_comparison.py and test_study.py), so that the default run stays within its time.
SLOW = {"calibration.ipynb", "paper_reproduction.ipynb"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n
                                  for n in sorted(EXECUTED)])
def test_notebook_executes(name, monkeypatch):
    # jupyter_core warns (DeprecationWarning, an error here) unless the platformdirs
    # layout is chosen explicitly
    monkeypatch.setenv("JUPYTER_PLATFORM_DIRS", "1")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    _quick(nb)
    client = nbclient.NotebookClient(nb, timeout=EXECUTED[name], kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()
    errors = [out for cell in nb.cells if cell.cell_type == "code"
              for out in cell.get("outputs", []) if out.get("output_type") == "error"]
    assert not errors


@pytest.mark.parametrize("name", sorted(EXECUTED))
def test_committed_notebook_has_no_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.get("outputs", []) == [] and cell.get("execution_count") is None
