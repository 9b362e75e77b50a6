"""notebooks/dashboard.ipynb runs top to bottom and displays the dashboard."""

from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "dashboard.ipynb"


@pytest.mark.notebook
def test_dashboard_notebook_executes(monkeypatch):
    # jupyter_core warns (DeprecationWarning) unless the platformdirs layout is chosen
    monkeypatch.setenv("JUPYTER_PLATFORM_DIRS", "1")
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") and c.get("execution_count") is None
               for c in nb.cells if c.cell_type == "code"), "commit the notebook stripped"
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    # the Dashboard renders as a Panel model (the notebook extension's exec mimetype)
    shown = [o for o in nb.cells[2].outputs if o.output_type == "execute_result"]
    assert shown and "application/vnd.holoviews_exec.v0+json" in shown[0]["data"]
    assert not [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
                if o.output_type == "error" or o.get("name") == "stderr"]
    printed = "".join(o.get("text", "") for o in nb.cells[4].outputs)
    assert "mean PA pressure" in printed and "WU" in printed
