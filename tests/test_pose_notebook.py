"""notebooks/05_pose.ipynb runs top to bottom."""


def test_pose_notebook_runs(notebook_runner):
    notebook_runner("05_pose.ipynb")
