"""Never-seen objects and tables (issue 19, items 1–3 and the evaluation of item 6): user-style
mesh files and tables from the generator, placement from the collision geometry for any mesh
origin and file type, materials that fail visibly, hard images in NIM / GNG, the ground-truth
graspability and the attribution of every object not born to a stage."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from oac_drake.errors import InputError


# ------------------------------------------------------------------------------ helpers
def _box_file(path: Path, extents, origin: str, units: float = 1.0, up: str = "z",
              color=(200, 60, 40)):
    """A box mesh file (any trimesh-writable type) whose origin is at its bottom centre, its
    centre, its lowest corner or 0.8 m away; in file units (``units``: m per unit)."""
    import trimesh

    b = trimesh.creation.box(extents=extents)          # centred
    lo = b.bounds[0]
    shift = {"bottom": [0, 0, -lo[2]], "centre": [0, 0, 0], "corner": -lo,
             "far": [0.5, -0.6, 0.2]}[origin]
    b.apply_translation(shift)
    if up == "y":
        b.apply_transform(np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]))
    b.apply_scale(1.0 / units)
    b.visual.vertex_colors = list(color) + [255]
    data = b.export(file_type=path.suffix[1:])
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def _scenario(tmp_path, objects: list[dict], seed: int = 0):
    import yaml

    from oac_drake.scenario import load_scenario

    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(dict(seed=seed, objects=objects)))
    return load_scenario(p)


# ------------------------------------------------------------------------------ placement
def test_rpy_round_trip_and_polygons():
    """rpy ↔ matrix round trip (Drake's convention), convex hull, separating-axis test."""
    from pydrake.math import RollPitchYaw

    from oac_drake.station.placement import (convex_hull_2d, polygons_clear, rpy_deg_of,
                                             rpy_matrix)

    rng = np.random.default_rng(0)
    for _ in range(20):
        rpy = rng.uniform([-180, -89, -180], [180, 89, 180])
        R = rpy_matrix(rpy)
        np.testing.assert_allclose(R, RollPitchYaw(np.deg2rad(rpy)).ToRotationMatrix().matrix(),
                                   atol=1e-12)
        np.testing.assert_allclose(rpy_matrix(rpy_deg_of(R)), R, atol=1e-9)
    sq = convex_hull_2d(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float))
    assert len(sq) == 4
    assert polygons_clear(sq, sq + [1.2, 0], 0.1)
    assert not polygons_clear(sq, sq + [1.05, 0], 0.1)       # 5 cm apart < 10 cm clearance
    assert not polygons_clear(sq, sq + [0.5, 0.5], 0.0)       # overlapping


@pytest.mark.parametrize("origin", ["bottom", "centre", "corner", "far"])
def test_placement_puts_the_lowest_point_on_the_table(tmp_path, origin):
    """Whatever the mesh origin, the lowest point of the collision geometry starts
    SETTLE_HEIGHT above the table top, also when the mesh is turned (here 90° about x); a
    mesh in millimetres with its scale likewise."""
    from oac_drake.station.placement import (SETTLE_HEIGHT, collision_points, placement_poses,
                                             spec_of_entry)

    f = _box_file(tmp_path / f"b_{origin}.stl", [0.04, 0.06, 0.03], origin, units=0.001)
    sc = _scenario(tmp_path, [dict(name="a", mesh=f.name, scale=0.001, position=[0.0, 0.0, 0.0]),
                              dict(name="b", mesh=f.name, scale=0.001, position=[0.15, 0.0, 0.0],
                                   rpy_deg=[90, 0, 30])])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        X = placement_poses(sc)
    # a far origin puts the geometry off the table at these positions: said, naming the object
    assert (origin == "far") == any("'a' is placed off the table" in str(w.message)
                                    for w in caught)
    for o in sc.objects:
        p = collision_points(spec_of_entry(o), o.scale) @ X[o.name][:3, :3].T + X[o.name][:3, 3]
        assert abs(p[:, 2].min() - SETTLE_HEIGHT) < 1e-6, o.name
        np.testing.assert_allclose(X[o.name][:2, 3], o.position[:2])   # x, y: the origin's


def test_free_spots_use_true_footprints(tmp_path):
    """Objects without a position go to spots where their true footprints (not circles about
    their origins) clear each other by FREE_SPOT_CLEARANCE — here meshes whose origins lie far
    outside them, and long ones turned by a yaw — and a table with no room left says which
    object found no spot."""
    from oac_drake.errors import ScenarioError
    from oac_drake.station.placement import (FREE_SPOT_CLEARANCE, object_footprint,
                                             placement_poses, polygons_clear, spec_of_entry)

    f = _box_file(tmp_path / "far.ply", [0.14, 0.03, 0.03], "far")
    objs = [dict(name=f"o{i}", mesh=f.name, rpy_deg=[0, 0, 37 * i]) for i in range(6)]
    sc = _scenario(tmp_path, objs, seed=3)
    X = placement_poses(sc)
    polys = []
    for o in sc.objects:
        fp = object_footprint(spec_of_entry(o), o.scale, o.rpy_deg)
        poly = fp.hull_xy + X[o.name][:2, 3]
        c = (poly.min(0) + poly.max(0)) / 2
        assert -0.26 <= c[0] <= 0.26 and -0.16 <= c[1] <= 0.23    # the geometry is on the table
        polys.append(poly)
    for i in range(len(polys)):
        for j in range(i):
            assert polygons_clear(polys[i], polys[j], FREE_SPOT_CLEARANCE - 1e-9)
    big = _box_file(tmp_path / "big.stl", [0.45, 0.4, 0.02], "centre")
    sc2 = _scenario(tmp_path, [dict(name="p", mesh=big.name), dict(name="q", mesh=big.name)])
    with pytest.raises(ScenarioError, match="no free spot .* 'q'"):
        placement_poses(sc2)


def test_builtin_placements_unchanged():
    """The built-ins (frame O at the centre of the bottom face) start exactly where they did
    before placement from geometry: origin at the given position + SETTLE_HEIGHT."""
    from oac_drake.scenario import load_scenario
    from oac_drake.station.placement import SETTLE_HEIGHT, placement_poses

    for name in ("default", "complex_clutter", "simple_plane"):
        sc = load_scenario(name)
        X = placement_poses(sc)
        for o in sc.objects:
            assert np.array_equal(X[o.name][:3, 3], np.asarray(o.position) + [0, 0, SETTLE_HEIGHT])


def test_placement_issues_name_the_object_and_why():
    """The pure check after settling: fell off, off the table, out of the cameras' view,
    moved/turned; an object that stayed is not reported."""
    from oac_drake.scenario import Scenario
    from oac_drake.station.builder import stereo_calibration
    from oac_drake.station.placement import placement_issues

    st = stereo_calibration(Scenario())
    T = lambda x, y, z: np.array([[1, 0, 0, x], [0, 1, 0, y], [0, 0, 1, z], [0, 0, 0, 1.0]])
    X0 = {n: T(0, 0, 0) for n in ("stay", "fell", "off", "view", "rolled")}
    R = np.eye(4)
    R[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    X1 = {"stay": T(0.003, 0, 0), "fell": T(0.8, 0.1, -0.7), "off": T(0.7, 0.0, 0.02),
          "view": T(0.5, 0.0, 0.02), "rolled": T(0.05, 0, 0) @ R}
    issues = {i.name: i for i in placement_issues(X0, X1, cameras=(st.left, st.right))}
    assert set(issues) == {"fell", "off", "view", "rolled"}
    assert issues["fell"].kind == "fell_off" and "'fell'" in issues["fell"].reason
    assert issues["off"].kind == "off_table"
    assert issues["view"].kind == "out_of_view" and "moved out of the view" in issues["view"].reason
    assert issues["rolled"].kind == "moved" and "90°" in issues["rolled"].reason


def test_meshes_of_every_file_type_and_origin_stay_put(tmp_path):
    """Physics: 5 cm meshes of every supported file type (OBJ, PLY, STL, OFF, GLB), with their
    origins at the centre, a corner or far away, in m/cm/mm, one Y-up and one lying on its
    side, settle for 1.5 s on the table: none moves more than 2 mm (before, a mesh with its
    origin at its centre started half inside the table and was shot off it)."""
    from oac_drake.station.placement import settle_scenario

    specs = [("a.obj", "centre", 1.0, "z", [0, 0, 0]), ("b.ply", "corner", 0.01, "z", [0, 0, 40]),
             ("c.stl", "far", 0.001, "z", [0, 0, 0]), ("d.off", "centre", 1.0, "z", [90, 0, 0]),
             ("e.glb", "centre", 1.0, "y", [0, 0, 10])]
    from oac_drake.objects import mesh_object_spec
    from oac_drake.station.placement import object_footprint

    objs = []
    for i, (fname, origin, units, up, rpy) in enumerate(specs):
        f = _box_file(tmp_path / fname, [0.05, 0.04, 0.06], origin, units=units, up=up)
        # where the geometry should be; the entry's x, y is where the file's origin goes
        fp = object_footprint(mesh_object_spec(f"o{i}", f), units, rpy)
        xy = np.array([-0.2 + 0.1 * i, 0.02 * (i % 2)]) - fp.centre_xy
        objs.append(dict(name=f"o{i}", mesh=fname, scale=units, rpy_deg=rpy,
                         position=[float(xy[0]), float(xy[1]), 0.0]))
    sc = _scenario(tmp_path, objs)
    r = settle_scenario(sc, 1.5)
    assert r.issues == []
    for o in sc.objects:
        assert r.moved_m(o.name) < 0.002, (o.name, r.moved_m(o.name))
        assert r.settled[o.name][2, 3] > -0.5                     # still on the table


def test_station_warns_when_an_object_leaves(tmp_path):
    """The station's placement watch names an object that fell off the table while settling
    (here one placed over the table's edge), and one that starts inside another body."""
    from pydrake.systems.analysis import Simulator

    from oac_drake.station import build_station
    from oac_drake.station.placement import PlacementWarning

    f = _box_file(tmp_path / "b.obj", [0.04, 0.04, 0.04], "centre")
    sc = _scenario(tmp_path, [dict(name="edge", mesh=f.name, position=[0.62, 0.0, 0.0]),
                              dict(name="p", mesh=f.name, position=[0.0, 0.0, 0.0]),
                              dict(name="q", mesh=f.name, position=[0.02, 0.0, 0.0])])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        station, _ = build_station(sc, cameras=False)
        Simulator(station).AdvanceTo(0.6)
    msgs = [str(w.message) for w in caught if issubclass(w.category, PlacementWarning)]
    assert any("'edge'" in m and "fell off" in m for m in msgs), msgs
    assert any("'p'" in m and "inside 'q'" in m or "'q'" in m and "inside 'p'" in m
               for m in msgs), msgs


# ------------------------------------------------------------------------------ materials
def _textured_obj(path: Path, mtl: str | None, write_mtl: str | None = None):
    """An OBJ with texture coordinates naming ``mtl`` (None: no mtllib); ``write_mtl``: that
    file's text (None: the file is absent)."""
    import trimesh

    b = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    b.apply_translation([0, 0, 0.025])
    lines = [] if mtl is None else [f"mtllib {mtl}", "usemtl m"]
    lines += [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in b.vertices]
    lines += [f"vt {u:.3f} {v:.3f}" for u, v in np.random.default_rng(0).uniform(0, 1, (8, 2))]
    lines += [f"f {a}/{a} {c}/{c} {d}/{d}" for a, c, d in b.faces + 1]
    path.write_text("\n".join(lines) + "\n")
    if write_mtl is not None:
        (path.parent / mtl).write_text(write_mtl)
    return path


@pytest.mark.parametrize("case", ["missing_mtl", "broken_mtl", "missing_texture"])
def test_broken_material_warns_once_and_renders_visibly(tmp_path, case):
    """A missing or broken material library or texture gives ONE MeshMaterialWarning naming
    the file, and the mesh renders in the visible default colour (before: grey ≤ 40, no
    edges)."""
    from oac_drake.geometry.mesh_import import MeshMaterialWarning, import_mesh
    from oac_drake.station import build_station

    if case == "missing_mtl":
        f = _textured_obj(tmp_path / "m.obj", "gone.mtl")
        named = "gone.mtl"
    elif case == "broken_mtl":
        f = _textured_obj(tmp_path / "m.obj", "bad.mtl", "\x00\x01 garbage\nKd 1 0 0\n")
        named = "bad.mtl"
    else:
        f = _textured_obj(tmp_path / "m.obj", "ok.mtl", "newmtl m\nKd 0.8 0.8 0.8\nmap_Kd t.png\n")
        named = "t.png"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = import_mesh(f)
        import_mesh(f)                                  # memoised: no second warning
        sc = _scenario(tmp_path, [dict(name="o", mesh=f.name, position=[0.0, 0.0, 0.0])])
        station, info = build_station(sc)
    mats = [w for w in caught if issubclass(w.category, MeshMaterialWarning)]
    assert len(mats) == 1 and named in str(mats[0].message), [str(w.message) for w in mats]
    assert all(p.color is None and not p.textured for p in m.parts)
    img = station.GetOutputPort("left.rgb_image").Eval(station.CreateDefaultContext()).data
    uv, _ = info.stereo.left.project(np.array([[0.0, 0.0, 0.04]]))
    u, v = np.round(uv[0]).astype(int)
    assert img[v - 2:v + 3, u - 2:u + 3, :3].mean() > 90


# ------------------------------------------------------------------------------ generator
def test_unseen_meshes_have_users_properties(tmp_path):
    """Over a set of generated meshes every promised property occurs (origins, units, Y-up,
    each file type, broken and good materials, contrasts, open meshes, several and thin parts,
    wide and lying-only objects), sizes are 2–20 cm, and each file imports at its scale to the
    described size; the same (seed, index) writes the same bytes."""
    from oac_drake.geometry.mesh_import import import_mesh
    from oac_drake.object_sets import unseen_mesh

    ms = [unseen_mesh(0, i, tmp_path / "a") for i in range(120)]
    seen = lambda attr: {getattr(m, attr) for m in ms}
    assert seen("origin") == {"bottom", "centre", "corner", "far"}
    assert seen("units") == {"m", "cm", "mm"} and seen("up") == {"y", "z"}
    assert seen("file_type") == {"obj", "ply", "stl", "off", "glb"}
    assert {"mtl", "missing_mtl", "broken_mtl", "texture", "missing_texture", "vertex_colors",
            "pbr", "none"} <= seen("material")
    assert seen("contrast") == {"dark", "light", "low_contrast", "normal"}
    assert False in seen("watertight") and True in seen("thin")
    assert any(m.parts > 1 for m in ms) and any(m.wide for m in ms)
    assert any(m.fits_only_lying for m in ms)
    for m in ms[:30]:
        assert 0.02 - 1e-6 <= max(m.extent_m) <= 0.20 + 1e-6
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            im = import_mesh(m.path, scale=m.scale)
        np.testing.assert_allclose(np.sort(im.extent * m.scale), np.sort(m.extent_m), atol=2e-3)
    again = unseen_mesh(0, 7, tmp_path / "b")
    assert Path(again.path).read_bytes() == Path(ms[7].path).read_bytes()


def test_table_split_rule():
    """Tables below 1000 are the development set, from 1000 on the evaluation set; a range
    that mixes them is refused."""
    from oac_drake.object_sets import check_table_seeds, table_split

    assert table_split(999) == "development" and table_split(1000) == "evaluation"
    assert check_table_seeds(0, 100) == "development"
    assert check_table_seeds(1000, 100) == "evaluation"
    with pytest.raises(InputError, match="mix development"):
        check_table_seeds(950, 100)


def test_unseen_table_is_a_valid_scenario(tmp_path):
    """A generated table is a YAML scenario of 1–5 of its meshes with the right scales, in
    stable poses that are not only yaws (roll/pitch where the pose asks), whose objects rest
    where they were put (settling 1 s: no issue)."""
    from oac_drake.object_sets import unseen_table
    from oac_drake.station.placement import settle_scenario

    tilted = 0
    for seed in (3, 8):              # tables of cheap (convex) shapes: no CoACD in the test
        sc, meshes = unseen_table(seed, tmp_path)
        assert 1 <= len(sc.objects) <= 5 and Path(sc.source).name == "table.yaml"
        for o, m in zip(sc.objects, meshes):
            assert o.scale == m.scale and Path(o.mesh).name == Path(m.path).name
            tilted += abs(o.rpy_deg[0]) > 1 or abs(o.rpy_deg[1]) > 1
        assert settle_scenario(sc, 1.0).issues == []
    assert tilted >= 1


# ------------------------------------------------------------------------------ NIM / GNG
def _feat(xy, raw, gist=None):
    from oac_drake.memory.nim_features import ImageFeatures

    return ImageFeatures(xy=np.asarray(xy, float).reshape(-1, 2),
                         raw=np.asarray(raw, np.float32).reshape(-1, 3),
                         gist=np.zeros(4) if gist is None else np.asarray(gist, float),
                         shape=(64, 64))


def test_nim_counts_images_without_contours():
    """A study image and test images with no contour location are hard cases with
    ``hard="count"``: the experiment runs, such a test image is never counted correct, a test
    image with fewer than t is fixated at all its locations; the default still raises; a class
    without stored vectors gets likelihood 0 (log -inf) in the Bayes rule."""
    from oac_drake.memory.nim_class import NimParams, evaluate, hard_cases, store

    rng = np.random.default_rng(0)

    def img(c, n):
        return _feat(rng.uniform(5, 60, (n, 2)), rng.normal(c * 3.0, 0.3, (n, 3)),
                     gist=[c, 0, 0, 1])

    study = [img(0, 30), img(1, 30), _feat(np.zeros((0, 2)), np.zeros((0, 3)), [9, 9, 9, 9])]
    test = [img(0, 30), img(1, 30), img(1, 4), _feat(np.zeros((0, 2)), np.zeros((0, 3)))]
    with pytest.raises(InputError, match="contour locations"):
        evaluate(study, [0, 1, 2], test, [0, 1, 1, 2], [10], 10, False)
    for td in (False, True):
        out = evaluate(study, [0, 1, 2], test, [0, 1, 1, 2], [10], 10, td, hard="count")[0]
        assert out.shape == (4, 10)
        assert out[0, -1] and out[1, -1] and out[2, -1]      # short image: its 4, then kept
        assert not out[3].any()                               # no contour: never correct
    h = hard_cases(study, test, 10, 10)
    assert h["study_empty"] == [2] and h["test_empty"] == [3] and h["test_short"] == [2]
    mem = store(study, [0, 1, 2], 10, allow_short=True, params=NimParams(rule="bayes"))
    ll = mem.class_log_likelihood(mem.project(np.zeros(3))[0])
    assert np.isneginf(ll[2]) and np.all(np.isfinite(ll[:2]))
    with pytest.raises(InputError, match="every study image"):
        evaluate(study, [0, 1, 2], test, [0, 1, 1, 2], [500], 10, False, hard="count")


def _darken(ds_dir: Path, obj: str):
    """Make every view of ``obj`` near black (grey ≤ 3): an object with no edges."""
    import cv2

    for f in (ds_dir / obj).glob("*.png"):
        img = cv2.imread(str(f))
        cv2.imwrite(str(f), np.clip(img // 80, 0, 3).astype(np.uint8))


def test_nim_command_finishes_on_a_near_black_object(tmp_path, capsys):
    """`oac-drake nim` on a view set with a near-black object (no Canny edge in any view)
    finishes (exit 0) and reports the object's views as hard cases (before: aborted with "the
    test image has only 0 contour locations")."""
    from oac_drake.cli import main
    from oac_drake.memory.ar13 import make_synthetic_ar13

    ds_dir = tmp_path / "ds"
    ds = make_synthetic_ar13(ds_dir, n_classes=3, size=96, seed=2)
    dark = ds.objects[2]
    _darken(ds_dir, dark)
    out = tmp_path / "r.json"
    rc = main(["nim", "--dataset", str(ds_dir), "--top-down", "--s", "20", "--t", "15",
               "--patch-size", "32", "--scales", "3", "--json", str(out), "--no-progress",
               "--out", str(tmp_path / "o"), "--plot", str(tmp_path / "p.png")])
    assert rc == 0
    r = json.loads(out.read_text())
    h = r["hard_cases"]
    assert h["objects"] == [dark] and len(h["test_views_without_contours"]) == 12
    assert r["n_test"] == 36 and r["accuracy"] <= 2 / 3 + 1e-9
    assert "hard cases" in capsys.readouterr().out


def test_gng_command_finishes_on_a_near_black_object(tmp_path, capsys):
    """`oac-drake gng` on image folders with a near-black object finishes and reports its
    views without foreground."""
    import cv2

    from oac_drake.cli import main

    rng = np.random.default_rng(1)
    for k, name in enumerate(("red", "blue", "dark")):
        (tmp_path / "v" / name).mkdir(parents=True)
        for i in range(8):
            img = np.zeros((48, 48, 3), np.uint8)
            col = [(40, 40, 220), (220, 60, 40), (2, 2, 2)][k]
            cv2.circle(img, (24 + int(rng.integers(-3, 4)), 24), 12 + i % 3, col, -1)
            cv2.imwrite(str(tmp_path / "v" / name / f"{i}.png"), img)
    out = tmp_path / "g.json"
    rc = main(["gng", "--views", str(tmp_path / "v"), "--json", str(out), "--out",
               str(tmp_path / "o")])
    assert rc in (0, 3)                               # 3: GNG not converged, still a report
    r = json.loads(out.read_text())
    assert r["hard_cases"] == {"views_without_foreground": 8, "objects": {"dark": 8}}
    assert "no foreground pixel" in capsys.readouterr().out


# ------------------------------------------------------------------------------ graspability
def test_graspability_from_ground_truth():
    """Evaluation only: the 5 cm block in front of the arm is graspable (a grasp from above
    fits and is reachable), a 12 cm cube is wider than the jaws in every direction, and the
    block out of the arm's reach is not graspable either."""
    import trimesh

    from oac_drake.objects import get_object, object_mesh
    from oac_drake.station.graspable import graspability
    from oac_drake.station.ik import RobotIk

    ik = RobotIk(seed=1)
    block = object_mesh(get_object("block"))
    g = graspability(block, ik)
    assert g.graspable and g.opening <= 0.070 and g.X_WG is not None
    cube = trimesh.creation.box(extents=[0.12, 0.12, 0.12])
    cube.apply_translation([0, 0, 0.06])
    g2 = graspability(cube, ik)
    assert not g2.graspable and g2.fitting == 0 and "70 mm" in g2.reason
    far = block.copy()
    far.apply_translation([0.0, 0.55, 0.0])
    g3 = graspability(far, ik, max_ik_checks=4)
    assert not g3.graspable and g3.fitting > 0 and "reachable" in g3.reason


# ------------------------------------------------------------------------------ attribution
def _rec(objects, attempts, born=(), budget=""):
    from oac_drake.oac.failure_stages import EpisodeRecords

    return EpisodeRecords(objects={o.name: o for o in objects}, attempts=list(attempts),
                          born=tuple(born), outcome="explored", mode="explored", budget=budget)


def test_attribution_of_every_stage():
    """Constructed records: each object lands at the stage its records say (placement, no
    primitives, no EGA generated, no EGA after the reduction that removed the last ones,
    motion failed, closed on nothing, false success, lost at lift, slipped while turning,
    model too small, attempt budget) and a born object is born."""
    from oac_drake.oac.failure_stages import (AttemptTruth, ObjectTruth, attribute_failure,
                                              count_stages)

    full = {"co-colority": 5, "to region of interest": 5, "collision free (table/floor)": 4,
            "collision free (seen surfaces)": 3, "to reachable configurations": 1,
            "IK budget, collinear groups or self-collision": 2}
    objs = [ObjectTruth("fell", "'fell' fell off the table", (0,), (0,), ({},)),
            ObjectTruth("unseen", None, (0, 0), (0, 0), ({}, {})),
            ObjectTruth("flat", None, (7,), (0,), ({},)),
            ObjectTruth("far", None, (9, 9), (6, 4), (
                dict(full, **{"to region of interest": 0, "collision free (table/floor)": 0,
                              "collision free (seen surfaces)": 0,
                              "to reachable configurations": 0,
                              "IK budget, collinear groups or self-collision": 0}),
                dict(full, **{"to reachable configurations": 0,
                              "IK budget, collinear groups or self-collision": 0}))),
            ObjectTruth("waiting", None, (9,), (6,), (full,))] + [
        ObjectTruth(n, None, (9,), (6,), (full,)) for n in
        ("ik", "air", "fake", "lift", "turn", "small", "born")]
    atts = [AttemptTruth(0, 0, False, "motion failed: solve_ik: no solution", aimed_at="ik"),
            AttemptTruth(1, 0, False, "fully closed: nothing between the jaws", aimed_at="air"),
            AttemptTruth(2, 0, False, "false success: no primitive confirmed in 8 frames",
                         false_success=True, touched=("fake",)),
            AttemptTruth(3, 0, False, "lost during the lift (width 0.2 mm)", touched=("lift",)),
            AttemptTruth(4, 0, True, "holding", touched=("turn",), accumulation=dict(
                stop_reason="object slipped at frame 3: jaw width ...", born=False)),
            AttemptTruth(5, 0, True, "holding", touched=("small",), accumulation=dict(
                stop_reason="completed", born=False, model_size=3)),
            AttemptTruth(6, 1, True, "holding", touched=("born",), accumulation=dict(
                stop_reason="completed", born=True))]
    rec = _rec(objs, atts, born=("born",), budget="the attempt budget (6) was used up")
    got = {o.name: attribute_failure(o.name, rec) for o in objs}
    want = {"fell": "placement", "unseen": "no primitives on it", "flat": "no EGA generated",
            "far": "no EGA after reduction: to reachable configurations",
            "waiting": "attempt budget",
            "ik": "motion failed", "air": "closed on nothing", "fake": "false success",
            "lift": "lost at lift", "turn": "slipped while turning", "small": "model too small",
            "born": "born"}
    assert {k: v.stage for k, v in got.items()} == want
    assert "attempt budget" in got["waiting"].detail
    assert got["far"].detail.startswith("its last 3 EGA(s)")     # the better observation
    assert got["air"].attempts == (1,)
    counts = count_stages(got.values())
    assert sum(counts.values()) == len(objs) and list(counts)[0] == "born"


def test_attribution_uses_the_last_attempt_and_aim():
    """The last attempt on an object names its stage; an attempt that moved nothing counts
    for the object it was aimed at; a birth record whose grasp held no true object is a false
    success for the object it was aimed at."""
    from oac_drake.oac.failure_stages import AttemptTruth, ObjectTruth, attribute_failure

    o = ObjectTruth("x", None, (5,), (3,), ({"co-colority": 3},))
    atts = [AttemptTruth(0, 0, False, "fully closed: nothing between the jaws", aimed_at="x"),
            AttemptTruth(1, 0, False, "lost during the lift (width 1 mm)", touched=("x", "y"))]
    assert attribute_failure("x", _rec([o], atts)).stage == "lost at lift"
    atts2 = [AttemptTruth(0, 0, True, "holding", aimed_at="x",
                          accumulation=dict(stop_reason="completed", born=True))]
    assert attribute_failure("x", _rec([o], atts2)).stage == "false success"
    # the sequencers' structured stage wins over the wording of the reason
    atts3 = [AttemptTruth(0, 0, False, "halted too wide for a pinch (52.0 mm)", aimed_at="x",
                          stage="halted too wide")]
    assert attribute_failure("x", _rec([o], atts3)).stage == "halted too wide"
    from oac_drake.oac.failure_stages import REDUCTIONS

    kept = ObjectTruth("x", None, (5,), (3,), ({r: 2 for r in REDUCTIONS},))
    rec = _rec([kept], [], budget="the time budget ran out (no object born (300 s))")
    assert attribute_failure("x", rec).stage == "time budget"


def test_bench_summary_and_figure():
    """The benchmark's summary counts per stage and the born share of the graspable objects;
    its figure and docs table come from it."""
    from oac_drake.benchmarks.unseen import markdown, stage_figure, summarise

    def obj(name, stage, graspable):
        return dict(name=name, stage=stage, born=stage == "born", graspable=graspable)

    tables = [dict(objects=[obj("a", "born", True), obj("b", "lost at lift", True),
                            obj("c", "no primitives on it", False)], births=[{}],
                   false_births=0, caught_false_successes=1),
              dict(objects=[obj("d", "born", True), obj("e", "placement", False)],
                   births=[{}, {}], false_births=1, caught_false_successes=0)]
    s = summarise(tables)
    assert s["objects"] == 5 and s["graspable"] == 3 and s["born_graspable"] == 2
    assert abs(s["born_of_graspable"] - 2 / 3) < 1e-12 and s["lost_at_placement"] == 1
    assert s["false_success_rate"] == 1 / 3
    assert s["stages"] == {"placement": 1, "no primitives on it": 1, "lost at lift": 1}
    assert s["stages_graspable"] == {"lost at lift": 1}
    fig = stage_figure(s)
    assert len(fig.axes[0].patches) == 2 * 4                     # born + 3 stages, 2 stacks
    assert "| objects lost at placement | 1 | 0 |" in markdown({"summary": s})


def test_bench_table_errors_are_rows_not_aborts(tmp_path):
    """A table that cannot run (here: its folder is a file) is reported in its row, so the
    sweep goes on and the summary lists it."""
    from oac_drake.benchmarks.unseen import summarise, unseen_table_task

    blocker = tmp_path / "x"
    blocker.write_text("not a folder")
    row = unseen_table_task(dict(table=11, dir=str(blocker), max_objects=1, t_max=10.0))
    assert row["error"] and row["objects"] == []
    assert summarise([row])["table_errors"][0]["table"] == 11


def test_a_table_whose_process_aborts_is_a_row_not_the_end_of_the_sweep(tmp_path, monkeypatch):
    """A table whose simulation kills its process (as a failed C++ check inside Drake does:
    SIGABRT, which Python cannot catch) comes back as a row with the exit code and the last
    message, and the summary lists it; a child that finishes returns its row. The child here is
    a stand-in for the Python interpreter."""
    import sys

    from oac_drake.benchmarks.unseen import summarise, unseen_table_task

    dying = tmp_path / "dying.sh"
    dying.write_text("#!/bin/sh\necho 'vtkEGLRenderWindow: noise' >&2\n"
                     "echo \"Failure at multibody_plant.h:2897 in SetPositions(): condition "
                     "'AllFinite(q)' failed.\" >&2\nkill -ABRT $$\n")
    dying.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(dying))
    row = unseen_table_task(dict(table=1014, dir=str(tmp_path), max_objects=1, t_max=10.0))
    assert row["objects"] == [] and "exit code -6" in row["error"]
    assert "AllFinite(q)" in row["error"] and "vtk" not in row["error"]
    assert summarise([row])["table_errors"][0]["table"] == 1014
    fine = tmp_path / "fine.sh"
    fine.write_text("#!/bin/sh\nprintf '{\"table\": 7, \"objects\": []}' > \"$4\"\n")
    fine.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(fine))
    assert unseen_table_task(dict(table=7, dir=str(tmp_path))) == {"table": 7, "objects": []}


@pytest.mark.slow
def test_bench_unseen_runs_a_development_table(tmp_path):
    """End to end on development table 11 (one cylinder): the explore phase runs, and its
    object gets a placement verdict, a graspability verdict from ground truth and a stage (or
    born); the row is strict JSON."""
    from oac_drake.benchmarks.unseen import unseen_table_task
    from oac_drake.jsonio import dumps
    from oac_drake.oac.failure_stages import STAGES, stage_key

    row = unseen_table_task(dict(table=11, dir=str(tmp_path), max_objects=1, t_max=150.0))
    assert "error" not in row, row.get("traceback")
    (o,) = row["objects"]
    assert o["placement"] is None and isinstance(o["graspable"], bool)
    assert o["stage"] == "born" or stage_key(o["stage"]) in STAGES
    assert o["born"] == (o["stage"] == "born") and row["split"] == "development"
    dumps(row)
