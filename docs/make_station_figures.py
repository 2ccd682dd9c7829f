"""Regenerate the station figures of README.md and docs/station.md:
``python docs/make_station_figures.py`` (needs chromium for the Meshcat screenshot)."""

from pathlib import Path

import cv2
import numpy as np

from oac_drake.browser import screenshot
from oac_drake.scenario import load_scenario
from oac_drake.oac.station_episode import run_station_episode

HERE = Path(__file__).resolve().parent
out = Path("/tmp/oac_station_figures")
run_station_episode(load_scenario("default"), out, progress=False)
left, right = cv2.imread(str(out / "left.png")), cv2.imread(str(out / "right.png"))
depth = cv2.imread(str(out / "depth.png"))
row = np.hstack([left, right, depth])
cv2.imwrite(str(HERE / "img" / "station_cameras.png"),
            cv2.resize(row, (row.shape[1] // 2, row.shape[0] // 2)))
shot = screenshot(out / "meshcat.html", out / "meshcat.png", width=900, height=600,
                  virtual_time_ms=20000)
cv2.imwrite(str(HERE / "img" / "station_meshcat.png"), cv2.imread(str(shot)))
print("wrote", HERE / "img")
