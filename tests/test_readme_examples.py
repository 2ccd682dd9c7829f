"""Every example of README.md runs as written (like a doctest), and the command examples of
docs/*.md parse and, where they need no data but what the docs name, run.

The README's fenced blocks are extracted from the file itself, so an edited example is the one
tested. What the README calls the user's own files (``L.png R.png stereo.yaml`` of a stereo
head calibrated with OpenCV, ``object_O.npz``, ``my_pair/``, ``my_objects/``, ``photo.png``,
``my_part.obj``) are made here first, the way a user would have them (an OpenCV
``stereoCalibrate``-style file without a world pose, a born model, a stereo directory of a new
scene, a folder of object photos on black, a mesh); then each command line runs in a shell
exactly as written, in that folder, with ``oac-drake`` on the PATH.

The set-up line (fresh clone, fresh venv, ``pip install -e .``, the whole ``oac-drake run``) is
a long job: :func:`test_readme_setup_line_on_a_fresh_clone` runs it with its real arguments.
The block that runs the test suite is what ``.ci/run`` executes (checked, not recursed into).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def blocks(path: Path) -> list[tuple[str, str]]:
    """(language, code) of every fenced block of a Markdown file, in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(path.read_text())]


def readme_blocks() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for lang, code in blocks(REPO / "README.md"):
        out.setdefault(lang, []).append(code)
    return out


def command_lines(code: str) -> list[str]:
    """The shell commands of a bash block (comment lines and blank lines dropped; a trailing
    comment is part of the line, as the shell reads it)."""
    return [ln for ln in code.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]


def _env() -> dict:
    return dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
                MPLBACKEND="Agg", PYTHONUNBUFFERED="1")


def _sh(line: str, cwd: Path, timeout: float = 1800) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", line], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=_env())


def test_readme_blocks_are_the_ones_these_tests_run():
    """The README has exactly the blocks below (a new block needs a test here): the set-up
    line, the test command, the your-data block (bash); the API example (python); the
    scenario example (yaml)."""
    b = readme_blocks()
    assert sorted(b) == ["bash", "python", "yaml"], sorted(b)
    assert len(b["bash"]) == 3 and len(b["python"]) == 1 and len(b["yaml"]) == 1
    setup, tests, data = b["bash"]
    assert command_lines(setup) == [
        "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/oac-drake run"]
    assert "pytest" in tests and "oac-drake primitives --left" in data


def test_readme_test_command_is_what_ci_runs():
    """README "Run the tests": its install and its pytest command are those of .ci/run (which
    runs them on every submission), so the block is not run from inside the suite."""
    (line,) = command_lines(readme_blocks()["bash"][1])
    ci = (REPO / ".ci" / "run").read_text()
    install, run = (p.strip() for p in line.split("&&"))
    assert install == ".venv/bin/pip install -e '.[dev,baseline]'"
    assert "pip install -q -e '.[dev,baseline]'" in ci
    assert run in ci, run


def test_readme_scenario_yaml_loads_and_builds(tmp_path):
    """The README's scenario YAML (with the mesh file it names) loads and builds a station."""
    import trimesh

    from oac_drake.scenario import load_scenario
    from oac_drake.station import build_station

    (tmp_path / "parts").mkdir()
    trimesh.creation.box((40, 30, 20)).export(tmp_path / "parts" / "bracket.obj")
    (tmp_path / "scene.yaml").write_text(readme_blocks()["yaml"][0])
    sc = load_scenario(tmp_path / "scene.yaml")
    assert [o.name for o in sc.objects] == ["block", "part", "can"]
    station, info = build_station(sc, cameras=False)
    assert station.num_input_ports() >= 2


@pytest.mark.slow
def test_readme_python_api_example_runs_and_prints_born_1(tmp_path):
    """The API example, as written: it stops at a terminal mode (not 40 s after the end) and
    prints what its comment says (``born 1``)."""
    (code,) = readme_blocks()["python"]
    expected = re.search(r"print\(.*\)\s*#\s*(.+)$", code, re.M).group(1).strip()
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=1800, env=_env())
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().splitlines()[0] == expected, (r.stdout, r.stderr[-2000:])


# ------------------------------------------------------------------------------------------
# the user's own files of "Use it on your data"
# ------------------------------------------------------------------------------------------

def _own_stereo_head(d: Path) -> None:
    """L.png, R.png and stereo.yaml as a user has them: a verged pair of a scene of boxes and
    the file a ``cv2.stereoCalibrate`` script writes (K1 D1 K2 D2 R T E F, imageSize as an
    array; no world pose)."""
    import cv2

    from oac_drake.perception.stereo_files import rig_from_calibration
    from oac_drake.perception.synthetic import box_polygons, look_at_camera, render_polygons
    from oac_drake.perception.types import StereoCalibration

    table = np.array([[-0.4, -0.4, 0], [0.4, -0.4, 0], [0.4, 0.4, 0], [-0.4, 0.4, 0]], float)
    polys, cols = [table], [(120, 110, 100)]
    for c, s, yaw, col in (((0.0, 0.0, 0.04), (0.08, 0.06, 0.08), 0.3, (200, 60, 60)),
                           ((0.12, 0.05, 0.03), (0.05, 0.10, 0.06), -0.5, (60, 180, 80))):
        faces = box_polygons(c, s, yaw)
        polys += faces
        cols += [tuple(int(v * f) for v in col) for f in (0.6, 1, 0.8, 0.9, 0.7, 0.75)]
    st = StereoCalibration(look_at_camera((-0.05, 0.55, 0.55), (0, 0, 0.05), name="left"),
                           look_at_camera((0.05, 0.55, 0.55), (0, 0, 0.05), name="right"))
    cv2.imwrite(str(d / "L.png"), render_polygons(st.left, polys, cols)[:, :, ::-1])
    cv2.imwrite(str(d / "R.png"), render_polygons(st.right, polys, cols)[:, :, ::-1])
    rig = rig_from_calibration(st)
    T = rig.T.reshape(3, 1)
    tx = np.array([[0, -T[2, 0], T[1, 0]], [T[2, 0], 0, -T[0, 0]], [-T[1, 0], T[0, 0], 0]])
    fs = cv2.FileStorage(str(d / "stereo.yaml"), cv2.FILE_STORAGE_WRITE)
    for k, v in (("K1", rig.K1), ("D1", np.zeros((1, 5))), ("K2", rig.K2),
                 ("D2", np.zeros((1, 5))), ("R", rig.R), ("T", T), ("E", tx @ rig.R)):
        fs.write(k, v)
    fs.write("imageSize", np.array([st.left.width, st.left.height]))
    fs.release()


def _run(argv: list[str], cwd: Path) -> None:
    r = subprocess.run([str(BIN / "oac-drake"), *argv], cwd=cwd, capture_output=True,
                       text=True, timeout=1800, env=_env())
    assert r.returncode == 0, (argv, r.stderr[-3000:])


@pytest.fixture(scope="module")
def user_folder(tmp_path_factory):
    """A folder holding the files the README's your-data block names."""
    import trimesh
    import yaml

    from oac_drake.benchmarks._common import jittered_scenario

    d = tmp_path_factory.mktemp("newcomer")
    _own_stereo_head(d)
    trimesh.creation.box((0.06, 0.04, 0.03)).export(d / "my_part.obj")
    work = d / "_making"
    work.mkdir()
    # a born model (the object the robot learned), and a stereo pair of a new scene with it
    _run(["birth", "--no-meshcat", "--out", str(work / "birth"), "--quiet"], work)
    shutil.copy(work / "birth" / "model_O.npz", d / "object_O.npz")
    scene = yaml.safe_load(jittered_scenario("default", np.random.default_rng(7), 0.03))
    (work / "scene.yaml").write_text(yaml.safe_dump(scene))
    _run(["primitives", "--scenario", str(work / "scene.yaml"), "--save-stereo", "--no-html",
          "--repeat", "1", "--out", str(work / "scene"), "--quiet"], work)
    shutil.copytree(work / "scene" / "stereo", d / "my_pair")
    # photos of a few objects on black, one folder per object, and one more photo
    _run(["views", "--objects", "box,mug,duck", "--views", "12", "--size", "96", "--out",
          str(work / "views"), "--quiet"], work)
    import json

    index = json.loads((work / "views" / "index.json").read_text())
    for k, v in enumerate(index["views"]):
        obj = index["objects"][int(v["class"])]
        (d / "my_objects" / obj).mkdir(parents=True, exist_ok=True)
        shutil.copy(work / "views" / v["file"], d / "my_objects" / obj / f"{k:03d}.png")
    shutil.copy(work / "views" / index["views"][1]["file"], d / "photo.png")
    shutil.rmtree(work)
    return d


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_readme_your_data_block_runs_as_written(user_folder):
    """Every command of "Use it on your data", in order, exactly as written, on the user's own
    files: each exits 0 (the commands that write into out/ read what earlier lines wrote).
    The stereo head's files give primitives in the left camera frame L with the Meshcat
    page (no world pose)."""
    code = readme_blocks()["bash"][2]
    failed = []
    for line in command_lines(code):
        r = _sh(line, user_folder)
        if r.returncode != 0:
            failed.append((line, r.returncode, r.stderr.strip().splitlines()[-3:]))
    assert failed == [], "\n".join(f"{ln}\n  -> exit {rc}: {err}" for ln, rc, err in failed)
    mine = user_folder / "out" / "mine"
    assert (mine / "primitives_3d_L.ply").is_file() and (mine / "primitives_3d.html").is_file()


@pytest.mark.slow
@pytest.mark.timeout(5400)
def test_readme_setup_line_on_a_fresh_clone(tmp_path):
    """The README's first command, as written, in a fresh clone of this repository's HEAD on
    this machine: a new venv, the light install (no Open3D, no test tools), the main job runs
    to its end — exit 0 (goal reached) or 3 (ran, goal not reached: the CLI's convention; the
    README says which this machine gives), never a usage, input or internal error — and writes
    out/run/lifecycle.json with every phase run. Whether the robot reaches the goal is the
    life cycle's figure (bench lifecycle) and the robustness tests' property, not this one's."""
    (line,) = command_lines(readme_blocks()["bash"][0])
    clone = tmp_path / "oac-drake"
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True, timeout=600)
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if not p.startswith(str(REPO)))
    r = subprocess.run(["bash", "-c", line], cwd=clone, capture_output=True, text=True,
                       timeout=5000, env=env)
    assert r.returncode in (0, 3), (r.returncode, r.stdout[-3000:], r.stderr[-3000:])
    m = json.loads((clone / "out" / "run" / "lifecycle.json").read_text())
    assert {"explore", "recognise"} <= set(m["phase_wall_seconds"]), m["phase_wall_seconds"]
    assert m["objects_born"] >= 1 and (r.returncode == 0) == bool(m["plan_success"]), m
    freeze = subprocess.run([str(clone / ".venv" / "bin" / "python"), "-m", "pip", "freeze"],
                            capture_output=True, text=True).stdout.lower()
    assert "open3d" not in freeze and "pytest" not in freeze     # the light install


# ------------------------------------------------------------------------------------------
# docs/*.md command examples
# ------------------------------------------------------------------------------------------

#: placeholders and synopsis notation: such lines are parsed (optional groups dropped), not run
PLACEHOLDER = re.compile(r"\b(DIR|NAME|OUT|FILE|PNG|ADDR|S|N)\b|\.\.\.|tcp://|\bmy_|\bpart\.stl"
                         r"|\bscan\.pcd")


def docs_command_lines() -> list[tuple[str, str]]:
    """(page, line) of every ``oac-drake`` command in a fenced block of docs/*.md."""
    out = []
    for page in sorted((REPO / "docs").glob("*.md")):
        for lang, code in blocks(page):
            if lang not in ("", "bash", "sh"):
                continue
            for ln in code.splitlines():
                if ln.strip().startswith("oac-drake "):
                    out.append((page.name, ln.split("#")[0].rstrip(" \\")))
    return out


def _argv(line: str) -> list[str]:
    line = re.sub(r"\[[^\[\]]*\]", "", line)       # optional groups of a synopsis
    return shlex.split(line)[1:]


def test_docs_command_examples_parse():
    """Every `oac-drake ...` line of the docs' code blocks is a valid command line (its
    options exist), synopsis notation aside; a `--scenario` it names exists."""
    from oac_drake.cli import build_parser
    from oac_drake.resources import scenario_path

    lines = docs_command_lines()
    assert len(lines) >= 20
    parser = build_parser()
    for page, line in lines:
        argv = _argv(line)
        try:
            args = parser.parse_args(argv)
        except SystemExit:
            raise AssertionError(f"docs/{page}: does not parse: {line}") from None
        sc = getattr(args, "scenario", None)
        if sc and not PLACEHOLDER.search(line):
            assert Path(sc).suffix or scenario_path(sc).is_file(), f"docs/{page}: {line}"
            if Path(sc).suffix:
                assert (REPO / sc).is_file(), f"docs/{page}: no file {sc}: {line}"


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_docs_command_examples_run(tmp_path):
    """The docs' commands that name no placeholder and are no benchmark run as written, page
    by page in order, from a folder laid out like a clone (``oac_drake/`` is there): exit 0."""
    (tmp_path / "oac_drake").symlink_to(REPO / "oac_drake")
    failed, ran = [], []
    for page, line in docs_command_lines():
        if PLACEHOLDER.search(line) or re.search(r"\[|\bbench\b", line):
            continue
        ran.append(line)
        r = _sh(line, tmp_path)
        if r.returncode != 0:
            failed.append((page, line, r.returncode, r.stderr.strip().splitlines()[-3:]))
    assert len(ran) >= 5, ran
    assert failed == [], "\n".join(f"docs/{p}: {ln}\n  -> exit {rc}: {e}"
                                   for p, ln, rc, e in failed)


# ------------------------------------------------------------------------------------------
# links between the pages
# ------------------------------------------------------------------------------------------

def github_slug(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading: lower case, punctuation (but - and _)
    dropped, spaces turned into hyphens."""
    text = re.sub(r"`|\*\*|__", "", heading.strip()).lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    seen: dict[str, int] = {}
    out = set()
    for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*$", text, re.M):
        s = github_slug(m.group(1))
        k = seen.get(s, 0)
        out.add(s if k == 0 else f"{s}-{k}")
        seen[s] = k + 1
    return out


def test_github_slug_of_the_grasps_heading():
    assert github_slug("Grasps (`oac_drake.grasping.grasp_io`)") == \
        "grasps-oac_drakegraspinggrasp_io"


def test_markdown_links_to_pages_and_anchors_resolve():
    """Every relative link of README.md and docs/*.md names an existing file, and every
    `#anchor` one of that page's headings as GitHub spells it."""
    bad = []
    for page in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]:
        text = FENCE.sub("", page.read_text())
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+://|mailto:", target):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                bad.append(f"{page.name}: {target}: no such file")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                bad.append(f"{page.name}: {target}: no heading with that anchor")
    assert bad == [], "\n".join(bad)


def test_grasp_boxes_on_a_low_poly_cad_mesh_finds_valid_grasps(tmp_path):
    """`oac-drake grasp-boxes my_part.obj` on a CAD-like mesh (a box: 8 vertices) samples its
    surface, so the pads touch points and valid hypotheses exist (README: grasps --valid-only
    reads them); with --surface-samples 0 (vertices only) none is valid."""
    import json

    import trimesh

    from oac_drake.cli import main

    trimesh.creation.box((0.06, 0.04, 0.03)).export(tmp_path / "my_part.obj")
    for n, expect_valid in (("2000", True), ("0", False)):
        js = tmp_path / f"gb{n}.json"
        assert main(["grasp-boxes", str(tmp_path / "my_part.obj"), "--surface-samples", n,
                     "--out", str(tmp_path / "o"), "--json", str(js), "--quiet"]) == 0
        valid = sum(h["valid"] for h in json.loads(js.read_text())["hypotheses"])
        assert (valid > 0) == expect_valid, (n, valid)
