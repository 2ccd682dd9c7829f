"""notebooks/06_nim.ipynb runs top to bottom (NIM-CLASS fixations, beliefs, GazeController)."""


def test_nim_notebook(notebook_runner):
    notebook_runner("06_nim.ipynb", timeout=300)
