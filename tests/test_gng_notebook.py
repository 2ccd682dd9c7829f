"""notebooks/04_gng.ipynb runs top to bottom."""


def test_notebook_04_gng(notebook_runner):
    notebook_runner("04_gng.ipynb")
