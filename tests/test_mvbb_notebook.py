"""notebooks/03_mvbb.ipynb runs top to bottom."""


def test_mvbb_notebook_runs(notebook_runner):
    notebook_runner("03_mvbb.ipynb")
