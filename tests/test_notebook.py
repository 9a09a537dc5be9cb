"""The tutorial notebook (examples/tutorial.ipynb) runs top to bottom and is committed clean.

The notebook runs in a fresh ``python3`` kernel (the interpreter running the tests, so the
installed smcde) in a temporary working directory, where it writes its files. Its budgets
are small: about 15 s on the 2-core CI machine, most of it kernel start and imports.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "tutorial.ipynb"


def _cells() -> list[dict]:
    return json.loads(NOTEBOOK.read_text(encoding="utf-8"))["cells"]


def test_notebook_is_committed_without_outputs():
    dirty = [i for i, cell in enumerate(_cells()) if cell["cell_type"] == "code"
             and (cell.get("outputs") or cell.get("execution_count") is not None)]
    assert not dirty, (f"{NOTEBOOK.name}: code cells {dirty} have outputs or execution "
                       "counts; clear them before committing (e.g. jupyter nbconvert "
                       "--clear-output --inplace examples/tutorial.ipynb)")


def test_notebook_uses_the_python3_kernel():
    meta = json.loads(NOTEBOOK.read_text(encoding="utf-8"))["metadata"]
    assert meta["kernelspec"]["name"] == "python3"


@pytest.mark.docs
def test_notebook_runs_top_to_bottom(tmp_path):
    nbformat = pytest.importorskip(
        "nbformat", reason="nbformat is not installed: pip install '.[test]' to run the notebook")
    nbclient = pytest.importorskip(
        "nbclient", reason="nbclient is not installed: pip install '.[test]' to run the notebook")
    pytest.importorskip(
        "ipykernel", reason="ipykernel is not installed: pip install '.[test]' to run the notebook")
    from nbclient.exceptions import CellExecutionError

    notebook = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(notebook, kernel_name="python3", timeout=300,
                                     resources={"metadata": {"path": str(tmp_path)}})
    try:
        client.execute()
    except CellExecutionError as exc:  # the message holds the cell and the traceback
        pytest.fail(f"{NOTEBOOK.name} failed:\n{exc}", pytrace=False)
    errors = [i for i, cell in enumerate(notebook.cells) if cell.cell_type == "code"
              and any(out.output_type == "error" for out in cell.outputs)]
    assert not errors, f"{NOTEBOOK.name}: cells {errors} raised"
    # what the notebook says it wrote, where it was run
    assert (tmp_path / "tutorial-out" / "pendulum-log.csv").is_file()
    assert (tmp_path / "tutorial-out" / "pendulum-tuned.toml").is_file()
