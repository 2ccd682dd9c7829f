"""View-set renderer (ALOI and ar13 protocols) — small renders only."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oac_drake.errors import DataError, InputError, ModelError
from oac_drake.views import crop_box, load_view_set, render_aloi, render_ar13, resolve_objects


@pytest.fixture(scope="module")
def ar13_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("ar13")
    render_ar13(["can", "block"], d, image_size=64, progress=False)
    return d


def test_ar13_layout(ar13_dir):
    index = json.loads((ar13_dir / "index.json").read_text())
    assert index["protocol"] == "ar13" and index["image_size"] == [64, 64]
    assert index["objects"] == ["can", "block"]
    views = index["views"]
    assert len(views) == 26
    for v in views:
        assert set(v) >= {"object", "class", "view", "condition", "occluded", "file", "yaw_deg",
                          "light"}
        assert v["occluded"] == (v["view"] >= 8)
        assert (ar13_dir / v["file"]).is_file()
        assert len(v["light"]) == 3
    assert [v["view"] for v in views[:13]] == list(range(1, 14))
    assert views[0]["condition"] == "study" and views[10]["condition"] == "occlusion_lower"
    assert views[1]["yaw_deg"] != views[0]["yaw_deg"]


def test_ar13_conditions_change_the_image(ar13_dir):
    vs = load_view_set(ar13_dir)
    assert vs.images.shape == (26, 64, 64, 3) and vs.protocol == "ar13"
    can = vs.images[:13].astype(float)
    # Background is black in every view; the object covers a good part of the crop.
    assert can[:, 0, 0].max() == 0
    assert (can[0].sum(-1) > 30).mean() > 0.2
    # Occluders darken part of the object; light from the left vs right shades differently.
    bright = lambda im: (im.sum(-1) > 60).mean()
    assert bright(can[7]) < bright(can[0]) - 0.05
    assert bright(can[10]) < bright(can[0]) - 0.05
    left, right = can[4], can[5]
    w = left.shape[1]
    assert left[:, : w // 2].mean() > right[:, : w // 2].mean()
    assert right[:, w // 2:].mean() > left[:, w // 2:].mean()


def test_aloi_views_and_user_mesh(tmp_path):
    import trimesh

    # A mesh in millimetres without normals or material: centred, scaled, given a colour.
    mesh = trimesh.creation.box(extents=[40.0, 20.0, 90.0])
    mesh.apply_translation([500.0, 0.0, 0.0])
    path = tmp_path / "tall_box.obj"
    path.write_text(trimesh.exchange.obj.export_obj(mesh, include_normals=False))
    out = tmp_path / "aloi"
    index = render_aloi(f"ball,{path}", out, n_views=4, image_size=48, progress=False)
    assert index["objects"] == ["ball", "tall_box"]
    assert [v["angle_deg"] for v in index["views"][:4]] == [0.0, 90.0, 180.0, 270.0]
    vs = load_view_set(out)
    assert vs.images.shape == (8, 48, 48, 3)
    box = vs.images[4].astype(float)
    fg = box.sum(-1) > 20
    rows, cols = np.nonzero(fg)
    # Tall box fills the crop vertically; it is not grey (got a palette colour).
    assert rows.max() - rows.min() > 0.8 * 48
    mean = box[fg].mean(0)
    assert mean.max() - mean.min() > 20


def test_bad_inputs(tmp_path):
    with pytest.raises(ModelError, match="unknown object 'teapot'"):
        resolve_objects("teapot")
    with pytest.raises(ModelError, match="does not exist"):
        resolve_objects(str(tmp_path / "missing.obj"))
    with pytest.raises(InputError):
        resolve_objects("")
    with pytest.raises(InputError, match="at least 2"):
        render_ar13(["can"], tmp_path / "x", progress=False)
    with pytest.raises(InputError):
        render_aloi("can", tmp_path / "y", n_views=0, progress=False)
    with pytest.raises(DataError, match="not visible"):
        crop_box([np.zeros((5, 5), bool)])
    with pytest.raises(DataError, match="no index.json"):
        load_view_set(tmp_path)
    (tmp_path / "index.json").write_text(json.dumps({"objects": [], "views": []}))
    with pytest.raises(DataError, match="empty"):
        load_view_set(tmp_path)


def test_uniform_colour_option(tmp_path):
    render_aloi("box", tmp_path, n_views=2, image_size=32, progress=False, color=(0.7, 0.7, 0.7))
    im = load_view_set(tmp_path).images[0].astype(float)
    fg = im.sum(-1) > 30
    # Grey everywhere: channels equal up to shading (the box is red/white by default).
    assert np.abs(im[fg][:, 0] - im[fg][:, 1]).max() <= 3
    with pytest.raises(InputError, match="color"):
        resolve_objects("box", color=(2, 0, 0))


def test_textured_mesh_without_normals_keeps_its_texture(tmp_path):
    import cv2

    tex = np.zeros((64, 64, 3), np.uint8)
    tex[:, :32] = (0, 0, 255)      # BGR: red left half
    tex[:, 32:] = (255, 0, 0)      # blue right half
    cv2.imwrite(str(tmp_path / "tex.png"), tex)
    (tmp_path / "cube.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd tex.png\n")
    v = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    quads = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = ["mtllib cube.mtl"] + [f"v {a} {b} {c}" for a, b, c in v]
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "usemtl m"]
    lines += [f"f {q[0]}/1 {q[1]}/2 {q[2]}/3 {q[3]}/4" for q in quads]
    (tmp_path / "cube.obj").write_text("\n".join(lines) + "\n")
    render_aloi(str(tmp_path / "cube.obj"), tmp_path / "out", n_views=1, image_size=48,
                progress=False)
    im = load_view_set(tmp_path / "out").images[0].astype(int)
    red = (im[..., 0] > 80) & (im[..., 2] < 40)
    blue = (im[..., 2] > 80) & (im[..., 0] < 40)
    assert red.sum() > 30 and blue.sum() > 30
