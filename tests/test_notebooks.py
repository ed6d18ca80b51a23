"""Every notebook runs top to bottom in the small setting (REDOPT_NOTEBOOK_SMALL=1), and the ones
that run suites of their own write them into folders of their own."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="needs the 'test' or 'notebooks' extra")
nbclient = pytest.importorskip("nbclient", reason="needs the 'test' or 'notebooks' extra")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


@pytest.mark.parametrize("path", sorted(NOTEBOOKS.glob("*.ipynb")), ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("REDOPT_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("REDOPT_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
    )
    client.execute()  # raises CellExecutionError with the failing cell and its traceback
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"
    ]
    assert not errors
    if path.stem in OWN_FOLDERS:  # under results/notebooks/, apart from the docs' example folders
        assert sorted(p.name for p in tmp_path.iterdir()) == ["notebooks"]
        assert (tmp_path / OWN_FOLDERS[path.stem] / "results.parquet").is_file()


OWN_FOLDERS = {"03_your_own_resolver": "notebooks/03_your_own_resolver"}
"""Where a notebook writes the suite it runs itself, under its REDOPT_NOTEBOOK_OUT (``results/``)."""
