"""Issue 13: any user mesh through one import path; true contact by convex decomposition.

Every test states the property it checks. Meshes are made here (deterministic) in the formats
users have; the decomposition cache is a fresh temporary directory per test module.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from oac_drake.errors import MeshError, ModelError, OacError, ScenarioError


@pytest.fixture(scope="module", autouse=True)
def _cache(tmp_path_factory):
    """A private cache directory, so cached files from other runs cannot hide a bug."""
    import os

    old = os.environ.get("OAC_DRAKE_CACHE")
    os.environ["OAC_DRAKE_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if old is None:
        os.environ.pop("OAC_DRAKE_CACHE", None)
    else:
        os.environ["OAC_DRAKE_CACHE"] = old


def l_prism(a: float = 0.04, h: float = 0.03):
    """A closed L-shaped prism (three a×a squares, height h) as (vertices, faces)."""
    import trimesh

    poly = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float) * a
    n = len(poly)
    V = np.vstack([np.c_[poly, np.zeros(n)], np.c_[poly, np.full(n, h)]])
    F = []
    for i in range(n):
        j = (i + 1) % n
        F += [[i, j, n + j], [i, n + j, n + i]]
    for k in range(1, n - 1):     # the L is star-shaped about vertex 0
        F += [[0, k + 1, k], [n, n + k, n + k + 1]]
    m = trimesh.Trimesh(V, np.array(F), process=True)
    trimesh.repair.fix_normals(m)
    return m


def write_obj(path: Path, V, faces, header=()) -> Path:
    lines = list(header) + [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in V]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """The variants: no normals, quads/n-gons, several parts, millimetres, not closed, garbage."""
    import trimesh

    d = tmp_path_factory.mktemp("meshes")
    out = {}
    L = l_prism()
    out["no_normals"] = write_obj(d / "l_no_normals.obj", L.vertices, L.faces)
    # a hexagonal prism of quads with two hexagon (n-gon) caps, 50 mm across, 40 mm high
    a = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    ring = np.c_[0.025 * np.cos(a), 0.025 * np.sin(a)]
    V = np.vstack([np.c_[ring, np.zeros(6)], np.c_[ring, np.full(6, 0.04)]])
    F = [[i, (i + 1) % 6, 6 + (i + 1) % 6, 6 + i] for i in range(6)]
    F += [list(range(5, -1, -1)), list(range(6, 12))]
    out["quads_ngons"] = write_obj(d / "hex_quads.obj", V, F)
    # a GLB of two parts (a red box and a blue box beside it)
    scene = trimesh.Scene()
    for k, (c, x) in enumerate((([220, 30, 30, 255], -0.02), ([30, 30, 220, 255], 0.02))):
        b = trimesh.creation.box(extents=[0.03, 0.03, 0.04])
        b.visual.face_colors = c
        scene.add_geometry(b, node_name=f"part{k}",
                           transform=trimesh.transformations.translation_matrix([x, 0, 0.02]))
    out["parts"] = d / "two_parts.glb"
    out["parts"].write_bytes(scene.export(file_type="glb"))
    # a binary STL in millimetres (a 40 x 40 x 30 mm box resting on z = 0)
    box = trimesh.creation.box(extents=[40.0, 40.0, 30.0])
    box.apply_translation([0, 0, 15.0])
    out["millimetres"] = d / "brick_mm.stl"
    box.export(out["millimetres"])
    # a PLY cup-like open box (no top face): not closed, with vertex colours
    cup = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    cup.apply_translation([0, 0, 0.025])
    cup.update_faces(cup.face_normals[:, 2] < 0.5)
    cup.remove_unreferenced_vertices()
    cup.visual.vertex_colors = np.tile([30, 200, 30, 255], (len(cup.vertices), 1))
    out["not_closed"] = d / "open_box.ply"
    cup.export(out["not_closed"])
    out["garbage"] = d / "garbage.obj"
    out["garbage"].write_text("this is not a mesh\njust some text\n")
    return out


# ------------------------------------------------------------------------------ the importer

def test_import_cleans_triangulates_merges_and_adds_normals(meshes):
    """Every variant comes out as triangles, with a cached OBJ that has one normal per vertex."""
    from oac_drake.geometry.mesh_import import import_mesh

    for key in ("no_normals", "quads_ngons", "parts", "not_closed"):
        m = import_mesh(meshes[key])
        assert m.faces.shape[1] == 3 and len(m.faces) > 0, key
        for vp in m.parts:
            text = vp.path.read_text()
            nv = sum(1 for ln in text.splitlines() if ln.startswith("v "))
            nn = sum(1 for ln in text.splitlines() if ln.startswith("vn "))
            assert nv > 0 and nn == nv, key
    hexa = import_mesh(meshes["quads_ngons"])
    assert len(hexa.faces) == 6 * 2 + 2 * 4        # 6 quads -> 12, 2 hexagons -> 8 triangles
    assert hexa.is_watertight
    two = import_mesh(meshes["parts"])
    assert two.num_input_parts == 2 and "merged 2 parts" in two.notes
    reds = [p.color for p in two.parts if p.color and p.color[0] > 0.8]
    blues = [p.color for p in two.parts if p.color and p.color[2] > 0.8]
    assert len(two.parts) == 2 and reds and blues  # one visual per colour, colours kept
    assert not import_mesh(meshes["not_closed"]).is_watertight


def test_degenerate_and_duplicate_faces_are_dropped(tmp_path):
    """A zero-area face and a repeated face are removed and reported."""
    from oac_drake.geometry.mesh_import import import_mesh

    V = [[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.05]]
    F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [1, 2, 3], [0, 0, 1]]
    m = import_mesh(write_obj(tmp_path / "tet.obj", V, F))
    assert len(m.faces) == 4
    assert any("degenerate" in n for n in m.notes) and any("duplicate" in n for n in m.notes)


def test_millimetre_mesh_warns_and_scale_fixes_it(meshes):
    """A mesh 40 m across at scale 1 gets a warning suggesting scale 0.001; at 0.001 none."""
    from oac_drake.geometry import mesh_import

    mesh_import._WARNED.clear()
    with pytest.warns(mesh_import.MeshUnitsWarning, match=r"millimetres.*0\.001"):
        mesh_import.import_mesh(meshes["millimetres"], scale=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", mesh_import.MeshUnitsWarning)
        m = mesh_import.import_mesh(meshes["millimetres"], scale=0.001)
    assert np.allclose(m.trimesh(0.001).extents, [0.04, 0.04, 0.03])


@pytest.mark.parametrize("content, match", [
    ("this is not a mesh\n", "no faces found|cannot read"),
    (b"\x00\x01\x02binary junk" * 20, "no faces found|cannot read"),
])
def test_garbage_files_give_a_clear_error_naming_the_file(tmp_path, content, match):
    """Text or binary junk with a mesh suffix raises MeshError naming the file."""
    from oac_drake.geometry.mesh_import import import_mesh

    for suffix in (".obj", ".stl", ".glb", ".ply"):
        p = tmp_path / f"junk{suffix}"
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
        with pytest.raises(MeshError, match=match) as e:
            import_mesh(p)
        assert str(p) in str(e.value) and isinstance(e.value, OacError)
    with pytest.raises(MeshError, match="does not exist"):
        import_mesh(tmp_path / "missing.obj")
    (tmp_path / "a.dae").write_text("<xml/>")
    with pytest.raises(MeshError, match="unsupported mesh type"):
        import_mesh(tmp_path / "a.dae")


def test_point_cloud_ply_is_not_a_mesh(tmp_path):
    """A PLY of points only cannot be an object: the error says it holds a point cloud."""
    import trimesh

    from oac_drake.geometry.mesh_import import import_mesh

    trimesh.PointCloud(np.random.default_rng(0).random((20, 3))).export(tmp_path / "pc.ply")
    with pytest.raises(MeshError, match="PointCloud"):
        import_mesh(tmp_path / "pc.ply")


# ------------------------------------------------------------------------------ decomposition

def test_decomposition_is_cached_same_pieces_no_second_coacd_run(monkeypatch, tmp_path):
    """The second decomposition of the same geometry reads the cache: identical piece hashes and
    CoACD is not called again (counted)."""
    from oac_drake.geometry import convex_decomposition as cd

    monkeypatch.setenv("OAC_DRAKE_CACHE", str(tmp_path))
    calls = []
    real = cd._run_coacd
    monkeypatch.setattr(cd, "_run_coacd", lambda *a, **k: calls.append(1) or real(*a, **k))
    L = l_prism()
    first = cd.convex_decomposition(L)
    assert len(calls) == 1 and not first.from_cache and first.method == "coacd"
    assert first.num_pieces >= 2                     # an L is not convex
    second = cd.convex_decomposition(L.vertices, L.faces)
    assert len(calls) == 1 and second.from_cache
    assert second.piece_hashes == first.piece_hashes
    assert all(f.is_file() for f in second.files)
    # other parameters: a new key, CoACD runs again
    cd.convex_decomposition(L, params=cd.DecompositionParams(threshold=0.1))
    assert len(calls) == 2


def test_convex_mesh_is_one_piece_without_coacd(monkeypatch, tmp_path):
    """A box is kept as its own hull: one piece, CoACD never called."""
    import trimesh

    from oac_drake.geometry import convex_decomposition as cd

    monkeypatch.setenv("OAC_DRAKE_CACHE", str(tmp_path))
    monkeypatch.setattr(cd, "_run_coacd", lambda *a, **k: pytest.fail("CoACD called"))
    d = cd.convex_decomposition(trimesh.creation.box(extents=[0.1, 0.05, 0.02]))
    assert d.num_pieces == 1 and d.method == "convex"


def test_pieces_keep_the_cavity_of_a_mug():
    """The mug's convex pieces leave its inside empty (the old hull filled it) and cover the
    wall."""
    from oac_drake.objects import collision_meshes, get_object

    mug = get_object("mug")
    pieces = collision_meshes(mug)
    inside = np.array([[0, 0, 0.05], [0.02, 0.0, 0.08], [0.0, -0.025, 0.03]])
    wall = np.array([[0.038, 0.0, 0.05], [-0.038, 0.0, 0.08], [0.0, 0.038, 0.02]])
    assert not any(p.contains(inside).any() for p in pieces if len(p.faces))
    assert all(any(p.contains(w[None])[0] for p in pieces) for w in wall)
    hull = collision_meshes(replace(mug, mesh_collision="hull"))
    assert any(h.contains(inside).all() for h in hull)


def test_benchmark_function_reports_time_and_caching():
    """benchmark_decomposition times a fresh decomposition and a cached one of the same mesh."""
    from oac_drake.geometry.convex_decomposition import benchmark_decomposition

    r = benchmark_decomposition(700, verbose=False)
    assert 600 <= r["faces"] <= 800 and r["pieces"] >= 2
    assert r["first_seconds"] > 0 and r["cached_seconds"] < r["first_seconds"]
    assert r["cached_same_pieces"]


# ------------------------------------------------------------------------------ mass properties

def test_inertia_of_a_mesh_box_equals_the_analytic_box(tmp_path):
    """A box mesh of mass m, sides a, b, c: I = m/12 diag(b²+c², a²+c², a²+b²) to 1e-6."""
    import trimesh

    from oac_drake.objects import mesh_object_spec, object_mass_properties

    a, b, c, m = 0.06, 0.04, 0.1, 0.37
    box = trimesh.creation.box(extents=[a, b, c])
    box.apply_translation([0.01, -0.02, c / 2])
    p = tmp_path / "box.obj"
    p.write_text(trimesh.exchange.obj.export_obj(box, include_normals=False))
    mp = object_mass_properties(mesh_object_spec("box", p, mass=m))
    expected = m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    assert mp.mass == pytest.approx(m)
    assert np.allclose(mp.inertia, expected, rtol=1e-6, atol=1e-6 * expected.max())
    assert np.allclose(mp.com, [0.01, -0.02, c / 2], atol=1e-9)
    # without a mass: the default density times the volume
    from oac_drake.geometry.mass_properties import DEFAULT_DENSITY

    mp2 = object_mass_properties(mesh_object_spec("box", p))
    assert mp2.mass == pytest.approx(DEFAULT_DENSITY * a * b * c, rel=1e-9)


def test_centre_of_mass_of_an_l_shaped_mesh(tmp_path):
    """Three equal squares of an L: the centre of mass is at (5/6 a, 5/6 a, h/2), not at the
    bounding-box centre (a, a, h/2)."""
    from oac_drake.objects import mesh_object_spec, object_mass_properties, object_sdf

    a, h = 0.04, 0.03
    L = l_prism(a, h)
    p = write_obj(tmp_path / "l.obj", L.vertices, L.faces)
    spec = mesh_object_spec("ell", p, mass=0.2)
    mp = object_mass_properties(spec)
    assert np.allclose(mp.com, [5 / 6 * a, 5 / 6 * a, h / 2], atol=1e-9)
    assert "mesh volume" in mp.method
    sdf = object_sdf(spec)                        # the SDF carries that centre of mass
    assert f"{5 / 6 * a:.6f} {5 / 6 * a:.6f} {h / 2:.6f}" in sdf


def test_not_closed_mesh_falls_back_and_says_so(meshes):
    """An open box (no top) has no inside: the mass properties come from a fallback that is named
    (holes filled here), and the volume is the closed box's."""
    from oac_drake.geometry.mass_properties import solid_mass_properties, union_mass_properties
    from oac_drake.geometry.mesh_import import import_mesh

    m = import_mesh(meshes["not_closed"]).trimesh()
    mp = solid_mass_properties(m, mass=0.1)
    assert "not closed" in mp.method
    assert mp.volume == pytest.approx(0.05 ** 3, rel=1e-6)
    # the union of two overlapping convex pieces counts the overlap once
    A = np.array([[x, y, z] for x in (0, 2) for y in (0, 1) for z in (0, 1)], float)
    B = A + [1.0, 0, 0]
    u = union_mass_properties([A, B], resolution=90)
    assert u.volume == pytest.approx(3.0, rel=0.02)
    assert u.com == pytest.approx([1.5, 0.5, 0.5], abs=0.02)


# ------------------------------------------------------------------------------ physics

def _top_down(p, closing):
    y = np.asarray(closing, float)
    z = np.array([0.0, 0.0, -1.0])
    X = np.eye(4)
    X[:3, :3] = np.c_[np.cross(y, z), y, z]
    X[:3, 3] = p
    return X


@pytest.mark.slow
def test_mug_pinched_on_its_rim_and_lifted_only_with_convex_pieces():
    """A free-floating PG 70 closes on the mug's rim wall (4 mm, away from the handle) and lifts
    the mug >= 5 cm with the convex-piece collision; with the old solid hull the inner finger
    lands on the hull's top and the jaws close on nothing."""
    from oac_drake.objects import get_object
    from oac_drake.station.grasp_physics import simulate_grasp

    mug = get_object("mug")
    X = _top_down([-0.038, 0.0, 0.07], [1.0, 0.0, 0.0])     # closing radially across the wall
    ok = simulate_grasp(mug, X, opening=0.03)
    assert ok.success and ok.lift_achieved >= 0.05, ok
    assert 0.003 < ok.final_width < 0.012                    # the wall, not the whole mug
    old = simulate_grasp(replace(mug, mesh_collision="hull"), X, opening=0.03)
    assert not old.success and old.lift_achieved < 0.05, old


@pytest.mark.slow
def test_bowl_rim_and_mug_handle_can_be_pinched():
    """The bowl's rim wall and the mug's handle are held and lifted >= 5 cm."""
    from oac_drake.objects import get_object
    from oac_drake.station.grasp_physics import simulate_grasp

    bowl = simulate_grasp("bowl", _top_down([-0.068, 0.0, 0.04], [1.0, 0.0, 0.0]), opening=0.03)
    assert bowl.success and bowl.lift_achieved >= 0.05, bowl
    handle = simulate_grasp(get_object("mug"), _top_down([0.068, 0.0, 0.05], [0.0, 1.0, 0.0]),
                            opening=0.035)
    assert handle.success and handle.lift_achieved >= 0.05, handle


# ------------------------------------------------------------------------------ station, views, mvbb

@pytest.mark.slow
def test_every_variant_renders_in_the_station(meshes, tmp_path):
    """Each variant, put in a scenario by path (the mm STL with scale 0.001), is built into the
    station and its pixels appear in the stereo camera image (a colour of its own)."""
    from oac_drake.scenario import load_scenario
    from oac_drake.station.snapshot import station_snapshot

    cols = {"no_normals": [0.1, 0.8, 0.9], "quads_ngons": [0.1, 0.8, 0.1],
            "parts": None, "millimetres": [0.9, 0.9, 0.1], "not_closed": [0.9, 0.1, 0.9]}
    xs = {"no_normals": -0.22, "quads_ngons": -0.11, "parts": 0.0, "millimetres": 0.11,
          "not_closed": 0.22}
    lines = ["objects:"]
    for k, c in cols.items():
        extra = ", scale: 0.001" if k == "millimetres" else ""
        col = "" if c is None else f", color: {c}"
        lines.append(f"  - {{name: {k}, mesh: {meshes[k]}, position: [{xs[k]}, 0.05, 0.0]"
                     f"{extra}{col}}}")
    f = tmp_path / "variants.yaml"
    f.write_text("\n".join(lines) + "\n")
    snap = station_snapshot(load_scenario(f), settle=0.2)
    gt = snap.ground_truth()
    im = snap.left_rgb.astype(int)
    r, g, b = im[..., 0], im[..., 1], im[..., 2]
    masks = {"no_normals": (g > 130) & (b > 150) & (r < 60),
             "quads_ngons": (g > 130) & (r < 60) & (b < 60),
             "parts": (b > 150) & (r < 60) & (g < 60),       # the GLB's own blue part
             "parts_red": (r > 150) & (g < 60) & (b < 60),   # and its red one
             "millimetres": (r > 150) & (g > 150) & (b < 60),
             "not_closed": (r > 150) & (b > 150) & (g < 60)}
    for k, m in masks.items():
        assert m.sum() > 150, k
        k = "parts" if k == "parts_red" else k
        # and where the object is: its projected bounding-box centre is near its pixels
        c_W = gt.object_mesh_W(snap.context, k).bounds.mean(axis=0)
        uv, _ = snap.stereo.left.project(c_W[None])
        ys, xs_ = np.nonzero(m)
        assert abs(xs_.mean() - uv[0, 0]) < 40, k
    for k in cols:   # resting on the table, not sunk or launched
        assert -0.004 < gt.X_WO(snap.context, k)[2, 3] < 0.01, k


def test_garbage_mesh_in_a_scenario_is_a_scenario_error(meshes, tmp_path):
    """A garbage mesh file in a scenario: ScenarioError naming the scenario, the field and the
    file."""
    from oac_drake.scenario import load_scenario

    f = tmp_path / "bad.yaml"
    f.write_text(f"objects:\n  - {{name: junk, mesh: {meshes['garbage']}}}\n")
    with pytest.raises(ScenarioError, match=r"objects\[0\]\.mesh: .*garbage\.obj.*no faces"):
        load_scenario(f)


def test_scenario_accepts_every_mesh_format_and_rejects_others(meshes, tmp_path):
    """mesh: takes OBJ/PLY/STL/GLB paths (relative to the file) and rejects e.g. .dae."""
    from oac_drake.scenario import load_scenario

    for k in ("no_normals", "not_closed", "parts", "millimetres"):
        f = meshes[k].parent / f"{k}.yaml"
        f.write_text(f"objects:\n  - {{name: o, mesh: {meshes[k].name}, scale: 0.001}}\n"
                     if k == "millimetres" else f"objects:\n  - {{name: o, mesh: {meshes[k].name}}}\n")
        assert Path(load_scenario(f).objects[0].mesh) == meshes[k].resolve()
    (tmp_path / "x.dae").write_text("<xml/>")
    (tmp_path / "s.yaml").write_text("objects:\n  - {name: o, mesh: x.dae}\n")
    with pytest.raises(ScenarioError, match=r"objects\[0\]\.mesh: expected a mesh file"):
        load_scenario(tmp_path / "s.yaml")


def test_views_command_renders_every_variant_and_refuses_garbage(meshes, tmp_path, capsys):
    """``oac-drake views`` renders each variant (object pixels in every view) and exits non-zero
    with a message, not a traceback, on the garbage file."""
    from oac_drake.cli import main
    from oac_drake.views import load_view_set

    items = [str(meshes[k]) for k in ("no_normals", "quads_ngons", "parts", "millimetres",
                                      "not_closed")]
    out = tmp_path / "views"
    rc = main(["views", "--objects", ",".join(items), "--views", "2", "--size", "32",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    vs = load_view_set(out)
    assert vs.images.shape[0] == 10
    for im in vs.images:
        assert (im.astype(int).sum(-1) > 40).sum() > 30    # the object on the black background
    rc = main(["views", "--objects", str(meshes["garbage"]), "--views", "1", "--out",
               str(tmp_path / "v2"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc != 0 and "garbage.obj" in err and "no faces" in err and "Traceback" not in err


def test_mvbb_command_reads_every_variant_and_refuses_garbage(meshes, tmp_path, capsys):
    """``oac-drake mvbb FILE`` decomposes each variant (the mm STL with --scale 0.001: a root
    box of 40 x 40 x 30 mm) and exits non-zero with a message on the garbage file."""
    from oac_drake.cli import main

    for k in ("no_normals", "quads_ngons", "parts", "not_closed"):
        assert main(["mvbb", str(meshes[k]), "--json", str(tmp_path / f"{k}.json")]) == 0, k
        assert json.loads((tmp_path / f"{k}.json").read_text())["num_points"] >= 8
    assert main(["mvbb", str(meshes["millimetres"]), "--scale", "0.001", "--json",
                 str(tmp_path / "mm.json")]) == 0
    capsys.readouterr()
    assert main(["mvbb", str(meshes["garbage"])]) == 1
    err = capsys.readouterr().err
    assert "garbage.obj" in err and "no faces" in err and "Traceback" not in err
    d = json.loads((tmp_path / "mm.json").read_text())
    assert d["num_points"] == 8


# ------------------------------------------------------------------------------ point clouds

def test_point_cloud_formats_and_scale(tmp_path):
    """PLY (points only), PCD (ascii and binary), XYZ and NPY give the same points, times
    --scale; a compressed PCD without Open3D names the extra to install."""
    import builtins

    import trimesh

    from oac_drake.geometry.pointcloud_io import load_geometry, load_points

    P = np.random.default_rng(3).random((40, 3))
    np.save(tmp_path / "p.npy", P)
    np.savetxt(tmp_path / "p.xyz", P)
    trimesh.PointCloud(P).export(tmp_path / "p.ply")
    head = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            f"WIDTH {len(P)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(P)}\n")
    (tmp_path / "a.pcd").write_text(head + "DATA ascii\n" + "\n".join(
        " ".join(f"{v:.7f}" for v in row) for row in P) + "\n")
    (tmp_path / "b.pcd").write_bytes((head + "DATA binary\n").encode()
                                     + P.astype("<f4").tobytes())
    for name in ("p.npy", "p.xyz", "p.ply", "a.pcd", "b.pcd"):
        q = load_points(tmp_path / name, scale=0.5)
        assert q.shape == (40, 3) and np.allclose(q, 0.5 * P, atol=1e-6), name
        assert not load_geometry(tmp_path / name).is_mesh
    (tmp_path / "c.pcd").write_bytes((head + "DATA binary_compressed\n").encode() + b"\0" * 16)
    real_import = builtins.__import__

    def no_open3d(name, *a, **k):
        if name == "open3d":
            raise ImportError("no open3d")
        return real_import(name, *a, **k)

    builtins.__import__ = no_open3d
    try:
        with pytest.raises(ModelError, match=r"Open3D.*baseline"):
            load_points(tmp_path / "c.pcd")
    finally:
        builtins.__import__ = real_import
    with pytest.raises(OacError, match="scale"):
        load_points(tmp_path / "p.npy", scale=0.0)


@pytest.mark.slow
def test_open_cup_mass_from_its_convex_pieces(tmp_path):
    """A cup without a top (a circular hole trimesh cannot fill) gets its mass properties from
    the union of its convex pieces, and says so; the centre of mass stays on its axis."""
    import trimesh

    from oac_drake.objects import mesh_object_spec, object_mass_properties

    from oac_drake.geometry.convex_decomposition import DecompositionParams

    cup = trimesh.creation.revolve(np.array([[0.0, 0.0], [0.03, 0.0], [0.03, 0.06]]), sections=16)
    assert not cup.is_watertight
    p = tmp_path / "open_cup.obj"
    p.write_text(trimesh.exchange.obj.export_obj(cup, include_normals=False))
    # an open mesh makes CoACD remesh it first: a coarse remeshing keeps the test short
    fast = DecompositionParams(preprocess_resolution=25, mcts_iterations=20, mcts_nodes=6)
    mp = object_mass_properties(mesh_object_spec("cup", p, mass=0.1, decomposition=fast))
    assert "union of" in mp.method and "not closed" in mp.method
    assert mp.mass == pytest.approx(0.1)
    assert abs(mp.com[0]) < 0.003 and abs(mp.com[1]) < 0.003 and 0.0 < mp.com[2] < 0.06
    assert np.all(np.linalg.eigvalsh(mp.inertia) > 0)


def test_grasp_boxes_command_reads_meshes_with_scale(meshes, tmp_path, capsys):
    """``oac-drake grasp-boxes FILE --scale`` reads a millimetre STL and a GLB; garbage exits 1."""
    from oac_drake.cli import main

    assert main(["grasp-boxes", str(meshes["millimetres"]), "--scale", "0.001", "--table-z",
                 "0", "--json", str(tmp_path / "g.json")]) == 0
    d = json.loads((tmp_path / "g.json").read_text())
    assert max(d["root"]["extent"]) == pytest.approx(0.04, abs=1e-4)
    assert main(["grasp-boxes", str(meshes["parts"])]) == 0
    capsys.readouterr()
    assert main(["grasp-boxes", str(meshes["garbage"])]) == 1
    assert "garbage.obj" in capsys.readouterr().err


def test_built_in_pieces_ship_with_the_package(monkeypatch, tmp_path):
    """The built-ins' convex pieces are found in the package (models/convex): with an empty
    cache no CoACD run is needed (regenerate with models/generate_models.py if this fails after
    a change of a built-in mesh, of the parameters or of CoACD)."""
    from oac_drake.geometry import convex_decomposition as cd
    from oac_drake.objects import BUILTIN_OBJECTS, part_decomposition

    monkeypatch.setenv("OAC_DRAKE_CACHE", str(tmp_path))
    monkeypatch.setattr(cd, "_run_coacd", lambda *a, **k: pytest.fail("CoACD called"))
    n = 0
    for spec in BUILTIN_OBJECTS.values():
        for part in spec.parts:
            if part.kind == "mesh" and part.collision:
                d = part_decomposition(spec, part)
                assert d.from_cache and cd.shipped_dir() in d.files[0].parents
                n += 1
    assert n >= 5     # mug body and handle, can, bowl, cone


def _spin_drift_mm(sdf: str, com_O, body_at_com: bool, h: float = 0.002) -> float:
    """How far (mm) the centre of mass of the object in ``sdf`` moves in 0.5 s while it spins
    at 5 rad/s about a vertical axis through it, in zero gravity (it should stay put)."""
    from pydrake.multibody.math import SpatialVelocity
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.analysis import Simulator

    plant = MultibodyPlant(h)
    (inst,) = Parser(plant).AddModelsFromString(sdf, "sdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    body = plant.GetBodyByName("body", inst)
    sim = Simulator(plant)
    ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    c_B = np.zeros(3) if body_at_com else np.asarray(com_O, float)   # the COM in B
    w = np.array([0.0, 0.0, 5.0])
    plant.SetFreeBodySpatialVelocity(ctx, body, SpatialVelocity(w, -np.cross(w, c_B)))
    sim.AdvanceTo(0.5)
    p = plant.EvalBodyPoseInWorld(ctx, body).multiply(c_B)
    return 1000 * float(np.linalg.norm(p - c_B))


def test_a_far_mesh_origin_does_not_make_the_turning_body_drift(tmp_path):
    """A user's mesh with its origin 0.8 m from its geometry: built with the body frame at the
    centre of mass (``body_at_com``, what the station does) it spins in place; with the body
    frame at the mesh origin Drake's step moves that origin along straight lines, and the
    centre of mass drifts outwards by r (ωh)²/2 per step (10 mm in 0.5 s here) — the drift
    that pushed held objects out of the jaws and made table 1014 of bench unseen diverge.
    Also: X_OB is that centre of mass there, and the identity for a built-in object (its
    origin on its bottom face, inside its bounding sphere: B = O, its simulation unchanged)."""
    import trimesh

    from oac_drake.objects import X_OB, mesh_object_spec, object_mass_properties, object_sdf

    box = trimesh.creation.box((0.1, 0.05, 0.05))
    box.apply_translation([0.8, 0.0, 0.025])
    p = write_obj(tmp_path / "far.obj", box.vertices, box.faces)
    spec = mesh_object_spec("far", p, mass=0.1)
    com = object_mass_properties(spec).com
    assert np.allclose(com, [0.8, 0.0, 0.025], atol=1e-6)
    assert np.allclose(X_OB(spec)[:3, 3], com) and np.allclose(X_OB(spec)[:3, :3], np.eye(3))
    from oac_drake.objects import get_object

    assert np.array_equal(X_OB(get_object("plate")), np.eye(4))
    assert object_sdf(get_object("plate"), body_at_com=True) == object_sdf(get_object("plate"))
    at_com = _spin_drift_mm(object_sdf(spec, body_at_com=True), com, True)
    at_origin = _spin_drift_mm(object_sdf(spec), com, False)
    assert at_com < 0.1, at_com
    assert at_origin > 5.0, at_origin


def test_ground_truth_reads_the_object_frame_not_the_body_frame(tmp_path):
    """The station's bodies sit at their centres of mass, so GroundTruth must turn X_WB back
    into X_WO: at t = 0 the pose it reports for a far-origin mesh is the pose the placement
    chose for O, and the logger's positions are O's origin too. Fails if a reader forgets
    X_OB (it would be off by the 0.8 m offset)."""
    import trimesh
    from pydrake.systems.analysis import Simulator

    from oac_drake.scenario import scenario_from_string
    from oac_drake.station.builder import build_station
    from oac_drake.station.ground_truth import GroundTruth, StationLogger
    from oac_drake.station.placement import placement_poses

    box = trimesh.creation.box((0.05, 0.04, 0.03))
    box.apply_translation([0.8, -0.3, 0.2])
    write_obj(tmp_path / "far.obj", box.vertices, box.faces)
    sc = scenario_from_string(f"objects:\n  - {{name: far, mesh: {tmp_path / 'far.obj'}, "
                              "position: [-0.5, 0.3, 0.0]}\n", str(tmp_path / "s.yaml"))
    station, _ = build_station(sc, cameras=False)
    ctx = station.CreateDefaultContext()
    gt = GroundTruth(station, sc)
    X = placement_poses(sc)["far"]
    assert np.allclose(gt.X_WO(ctx, "far"), X, atol=1e-9)
    assert np.linalg.norm(gt.X_OB("far")[:3, 3] - [0.8, -0.3, 0.2]) < 1e-6
    from pydrake.systems.framework import DiagramBuilder

    b = DiagramBuilder()
    st = b.AddSystem(station)
    log = b.AddSystem(StationLogger(GroundTruth(station, sc)))
    for n in ("body_poses", "X_WG", "gripper.width_measured"):
        b.Connect(st.GetOutputPort(n), log.GetInputPort(n))
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(0.01)
    assert np.allclose(log.positions[0][0], X[:3, 3], atol=1e-6)
