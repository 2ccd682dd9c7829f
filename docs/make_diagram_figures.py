"""Regenerate the OAC diagram pictures of README.md and docs/architecture.md:
``python docs/make_diagram_figures.py`` (needs Graphviz's ``dot``: ``apt-get install graphviz``).
``oac_diagram.svg``: the birth/explore diagram; ``oac_diagram_recognise.svg``: the recognise one."""

import subprocess
from pathlib import Path

from oac_drake import build_oac_diagram, load_scenario
from oac_drake.oac.config import OacConfig

HERE = Path(__file__).resolve().parent
for task, name in (("birth", "oac_diagram.svg"), ("recognise", "oac_diagram_recognise.svg")):
    oac = build_oac_diagram(load_scenario("simple_plane"), config=OacConfig(task=task))
    dot = oac.diagram.GetGraphvizString(max_depth=1, options={"plant/split": "I/O"})
    svg = subprocess.run(["dot", "-Tsvg"], input=dot.encode(), capture_output=True,
                         check=True).stdout
    (HERE / "img" / name).write_bytes(svg)
    print("wrote", HERE / "img" / name)
