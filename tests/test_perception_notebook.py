"""The perception notebook runs top to bottom."""


def test_02_primitives_notebook(notebook_runner):
    notebook_runner("02_primitives.ipynb")
