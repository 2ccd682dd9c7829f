"""notebooks/07_birth.ipynb runs top to bottom (one birth episode, 12 frames)."""


def test_birth_notebook(notebook_runner):
    notebook_runner("07_birth.ipynb")
