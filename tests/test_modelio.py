"""Saved models come back: every kind of oac_drake.modelio file reloads and gives the same answer,
and wrong, corrupt or newer files are refused with a message naming the file."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from oac_drake import modelio
from oac_drake.errors import DataError
from oac_drake.perception.io import load_primitives_ply, save_primitives_npz, save_primitives_ply
from oac_drake.perception.types import Primitives3D


def _primitives(n=40, seed=0, frame="O") -> Primitives3D:
    rng = np.random.default_rng(seed)
    return Primitives3D(rng.normal(0, 0.05, (n, 3)), rng.normal(size=(n, 3)),
                        rng.uniform(-np.pi, np.pi, n), rng.uniform(0, 1, (n, 3, 3)),
                        rng.uniform(0, 1, n), rng.uniform(0.001, 0.01, n), frame)


def _assert_same_primitives(a: Primitives3D, b: Primitives3D, atol=1e-15):
    """Same frame and arrays (1e-15: Primitives3D re-normalises directions on load)."""
    assert a.frame == b.frame
    for f in ("X", "direction", "phase", "color", "confidence", "length"):
        np.testing.assert_allclose(getattr(b, f), getattr(a, f), atol=atol, rtol=0, err_msg=f)


def test_primitives_model_file_round_trip_keeps_every_attribute_and_frame(tmp_path):
    P = _primitives()
    path = modelio.save_primitives(tmp_path / "model", P, command="oac-drake test")
    assert path.suffix == ".npz"
    _assert_same_primitives(P, modelio.load_primitives(path))
    h = modelio.read_header(path)
    assert h["format"] == "oac-drake-model" and h["version"] == 1 and h["kind"] == "primitives3d"
    assert h["frames"]["frame"] == "O" and h["units"]["X"] == "m"
    assert h["created_by"]["command"] == "oac-drake test"
    assert h["arrays"]["color"]["shape"] == [40, 3, 3]
    # the older headerless layout still loads
    _assert_same_primitives(P, modelio.load_primitives(save_primitives_npz(tmp_path / "old.npz",
                                                                           P)))


@pytest.mark.parametrize("binary", [True, False])
def test_ply_keeps_direction_side_colours_confidence_and_loads_back(tmp_path, binary):
    P = _primitives(frame="W")
    path = save_primitives_ply(tmp_path / "p.ply", P, binary=binary)
    head = path.read_bytes()[:2000].decode("ascii", "replace")
    for prop in ("tx", "ty", "tz", "left_r", "middle_g", "right_b", "confidence", "phase",
                 "red"):
        assert f" {prop}\n" in head
    for prop in ("nx", "ny", "nz"):          # the edge tangent is no surface normal
        assert f" {prop}\n" not in head
    Q = load_primitives_ply(path)
    # doubles for geometry are exact; colours, phase, confidence are float32 in the file
    np.testing.assert_array_equal(Q.X, P.X)
    np.testing.assert_allclose(Q.direction, P.direction, atol=1e-15)
    _assert_same_primitives(P, Q, atol=1e-6)
    assert modelio.load_primitives(path).frame == "W"
    seg = save_primitives_ply(tmp_path / "s.ply", P, segments=True)
    with pytest.raises(DataError, match="segment PLY"):
        load_primitives_ply(seg)


def test_errors_name_the_file_and_what_was_expected(tmp_path):
    P = _primitives()
    good = modelio.save_primitives(tmp_path / "p.npz", P)
    with pytest.raises(DataError, match=r"missing\.npz.*does not exist"):
        modelio.load_primitives(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"definitely not a zip")
    with pytest.raises(DataError, match=r"junk\.npz.*not an oac-drake model file"):
        modelio.load_primitives(tmp_path / "junk.npz")
    # a truncated archive
    (tmp_path / "cut.npz").write_bytes(good.read_bytes()[:200])
    with pytest.raises(DataError, match=r"cut\.npz"):
        modelio.load_primitives(tmp_path / "cut.npz")
    # another kind
    with pytest.raises(DataError, match=r"p\.npz: a 'primitives3d' model, expected a "
                                        r"'view_memory' model"):
        modelio.load_view_memory(good)
    # a newer version
    with np.load(good, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    h = json.loads(str(arrays.pop("header")))
    h["version"] = 99
    np.savez(tmp_path / "new.npz", header=np.array(json.dumps(h)), **arrays)
    with pytest.raises(DataError, match=r"new\.npz: oac-drake-model version 99.*upgrade"):
        modelio.load_primitives(tmp_path / "new.npz")
    # another program's npz, and an array missing
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(DataError, match=r"other\.npz: a \.npz archive without an oac-drake"):
        modelio.load_primitives(tmp_path / "other.npz")
    h["version"] = 1
    del arrays["confidence"]
    np.savez(tmp_path / "hole.npz", header=np.array(json.dumps(h)), **arrays)
    with pytest.raises(DataError, match=r"hole\.npz: primitives3d model is missing arrays "
                                        r"confidence"):
        modelio.load_primitives(tmp_path / "hole.npz")


def _views(seed=0):
    """Three coloured objects on black, 8 views each (turned and shifted)."""
    rng = np.random.default_rng(seed)
    imgs, labels = [], []
    for c, col in enumerate(((220, 40, 40), (40, 200, 60), (60, 80, 230))):
        for k in range(8):
            img = np.zeros((48, 48, 3), np.uint8)
            centre = (24 + int(rng.integers(-4, 5)), 24 + int(rng.integers(-4, 5)))
            box = cv2.boxPoints((centre, (18 + 4 * c, 12 + 2 * k % 5), 22.5 * k))
            cv2.fillPoly(img, [box.astype(np.int32)], col)
            cv2.circle(img, centre, 3 + c, (250, 250, 250), -1)
            imgs.append(img)
            labels.append(c)
    return np.stack(imgs), np.array(labels)


def test_view_memory_reloaded_classifies_every_view_the_same(tmp_path):
    from oac_drake.memory.cch import CCHExtractor
    from oac_drake.memory.gng import GrowingNeuralGas
    from oac_drake.memory.view_memory import ViewMemory

    imgs, y = _views()
    mem = ViewMemory(CCHExtractor(n_clusters=8, seed=0),
                     GrowingNeuralGas(e_max=300.0, r=60.0, random_state=0))
    mem.fit(imgs, y, ["red", "green", "blue"])
    path = modelio.save_view_memory(tmp_path / "gng.npz", mem)
    back = modelio.load_view_memory(path)
    assert modelio.read_header(path)["kind"] == "view_memory"
    for img in imgs:
        a, b = mem.classify(img), back.classify(img)
        assert (a.node, a.objects) == (b.node, b.objects)
        np.testing.assert_array_equal(a.activations, b.activations)
    # the older headerless file still loads
    old = mem._save_legacy(tmp_path / "legacy.npz")
    assert modelio.load_view_memory(old).classify(imgs[3]).node == mem.classify(imgs[3]).node


def test_nim_memory_reloaded_gives_the_same_decisions_and_beliefs(tmp_path):
    from oac_drake.memory.nim_class import classify, store
    from oac_drake.memory.nim_features import FeatureParams, extract_image_features

    fp = FeatureParams(patch_size=16, n_scales=2, n_orientations=4, grid=2)
    imgs, y = _views(1)
    study_idx = [0, 8, 16]
    feats = [extract_image_features(cv2.resize(im, (96, 96)), fp) for im in imgs]
    mem = store([feats[i] for i in study_idx], [0, 1, 2], s=10, rng=0)
    path = modelio.save_nim_memory(tmp_path / "nim.npz", mem, fp, ["red", "green", "blue"], 10)
    back = modelio.load_nim_memory(path)
    assert back.class_names == ("red", "green", "blue") and back.feature_params == fp
    assert back.s == 10
    for td in (False, True):
        for f in feats[1::5]:
            a = classify(mem, f, 8, top_down=td, rng=3)
            b = classify(back.memory, f, 8, top_down=td, rng=3)
            assert a.label == b.label
            np.testing.assert_array_equal(a.beliefs, b.beliefs)
            np.testing.assert_array_equal(a.fixations_xy, b.fixations_xy)


def test_pose_model_reloaded_estimates_the_same_pose_without_refitting(tmp_path):
    from oac_drake.geometry import se3
    from oac_drake.pose.primitives import fit_primitive_model, primitive_poses
    from oac_drake.pose.codebook import primitive_appearance

    from primitivekit import four_contour_object

    model_P = four_contour_object(4)  # four coloured straight contours
    model = fit_primitive_model(model_P, n_classes=4, levels=1, seed=0, n_particles=64,
                                n_relations=64)
    path = modelio.save_pose_model(tmp_path / "pose.npz", model, "primitives3d",
                                   meta={"frame": "O"})
    back = modelio.load_pose_model(path)
    assert back.input_kind == "primitives3d" and back.reference_frame == "O"
    c, s = np.cos(0.7), np.sin(0.7)
    T = se3.make_transform(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), [0.3, -0.1, 0.05])
    scene = model_P.transformed(T, "W")
    p, q = primitive_poses(scene)
    app = primitive_appearance(scene)
    a = model.estimate_pose(p, q, appearance=app)
    b = back.estimate_pose(p, q, appearance=app)
    np.testing.assert_array_equal(a.transform, b.transform)
    assert a.inlier_fraction == b.inlier_fraction
    # and the estimate is the motion applied (the model works, not only reloads)
    assert np.linalg.norm(b.transform[:3, 3] - T[:3, 3]) < 0.005


def test_ply_tangent_is_no_normal_in_open3d_and_trimesh(tmp_path):
    """Open3D and trimesh read the primitives PLY as points with colours and no normals (the
    tangent is the custom properties tx ty tz, which they do not take for normals)."""
    from oac_drake.optional import import_open3d

    P = _primitives(frame="W")
    path = save_primitives_ply(tmp_path / "p.ply", P)
    o3d = import_open3d("this test")
    pc = o3d.io.read_point_cloud(str(path))
    assert len(pc.points) == len(P) and pc.has_colors() and not pc.has_normals()
    np.testing.assert_allclose(np.asarray(pc.points), P.X, atol=1e-12)
    import trimesh

    t = trimesh.load(str(path), process=False)
    assert len(t.vertices) == len(P)
    ply = t.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    if ply is not None:
        np.testing.assert_allclose(np.stack([ply["tx"], ply["ty"], ply["tz"]], 1),
                                   P.direction, atol=1e-12)


def test_version_1_ply_with_the_tangent_in_nx_ny_nz_still_loads(tmp_path):
    """Files written before the tangent moved to tx ty tz (comment 'oac-drake primitives3d 1',
    direction in nx ny nz) load with the same directions."""
    P = _primitives(frame="O")
    n = len(P)
    rgb8 = np.clip(np.round(P.color[:, 1] * 255), 0, 255).astype(int)
    head = ["ply", "format ascii 1.0", "comment oac-drake primitives3d 1", "comment frame O",
            f"element vertex {n}"]
    names = (["x", "y", "z", "nx", "ny", "nz"], ["red", "green", "blue"],
             [f"{s}_{c}" for s in ("left", "middle", "right") for c in "rgb"],
             ["phase", "confidence", "length"])
    head += [f"property double {k}" for k in names[0]]
    head += [f"property uchar {k}" for k in names[1]]
    head += [f"property float {k}" for k in names[2] + names[3]]
    rows = []
    for k in range(n):
        vals = [*P.X[k], *P.direction[k]]
        rows.append(" ".join([repr(float(v)) for v in vals] + [str(v) for v in rgb8[k]]
                             + [repr(float(v)) for v in P.color[k].ravel()]
                             + [repr(float(P.phase[k])), repr(float(P.confidence[k])),
                                repr(float(P.length[k]))]))
    path = tmp_path / "v1.ply"
    path.write_text("\n".join(head + ["end_header"] + rows) + "\n")
    Q = load_primitives_ply(path)
    assert Q.frame == "O"
    np.testing.assert_allclose(Q.direction, P.direction, atol=1e-15)
    np.testing.assert_array_equal(Q.X, P.X)
    # a plain PLY's nx ny nz are surface normals, not directions
    plain = tmp_path / "plain.ply"
    plain.write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                     "property float y\nproperty float z\nproperty float nx\nproperty float ny"
                     "\nproperty float nz\nend_header\n0 0 0 0 0 1\n")
    np.testing.assert_allclose(load_primitives_ply(plain).direction, [[1.0, 0.0, 0.0]])
