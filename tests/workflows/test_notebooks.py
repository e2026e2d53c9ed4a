"""The notebooks in notebooks/ run top to bottom at small size (JAXSPH_SMALL=1).

Executed with nbclient on the ``python3`` kernel of the running interpreter (ipykernel),
from the notebooks/ directory; a cell that raises fails the test. The notebooks are
committed without outputs; nothing here writes them back.
"""

import pathlib
import re

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NB_DIR = pathlib.Path(__file__).resolve().parents[2] / "notebooks"
NOTEBOOKS = sorted(p.name for p in NB_DIR.glob("*.ipynb"))


def test_notebooks_present_and_without_outputs():
    assert NOTEBOOKS == ["01_quickstart.ipynb", "02_calibrate_to_piv.ipynb", "03_phase_diagram.ipynb"]
    for name in NOTEBOOKS:
        nb = nbformat.read(NB_DIR / name, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.outputs and cell.execution_count is None, f"{name}: commit without outputs"


def test_notebooks_leave_the_backend_alone_and_use_public_names():
    """No matplotlib.use (the harness sets MPLBACKEND; Jupyter shows plots inline) and no
    private attribute of a module or object (``X._name``; NamedTuple ``_replace`` is public)."""
    private = re.compile(r"\b[A-Za-z_][A-Za-z0-9_]*\._(?!replace\b|asdict\b|fields\b)[A-Za-z]")
    for name in NOTEBOOKS:
        nb = nbformat.read(NB_DIR / name, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert "matplotlib.use(" not in cell.source, f"{name}: leave the backend to the caller"
                hit = private.search(cell.source)
                assert hit is None, f"{name}: private name {hit.group(0)!r}"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_at_small_size(name, monkeypatch):
    monkeypatch.setenv("JAXSPH_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NB_DIR / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(NB_DIR)}})
    client.execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "small size" in text  # the kernel saw JAXSPH_SMALL=1
