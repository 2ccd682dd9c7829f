"""StereoPrimitiveExtractor LeafSystem: fixed input ports -> outputs (paper E §2)."""

import numpy as np
import pytest

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource
from pydrake.systems.sensors import ImageRgba8U

from oac_drake.errors import InputError
from oac_drake.perception.stereo import extract_primitives_3d
from oac_drake.perception.synthetic import box_polygons, render_polygons, stereo_head
from oac_drake.perception.types import Primitives2D, Primitives3D
from oac_drake.systems.stereo_primitives import (Primitives3DVisualizer, StereoPrimitiveExtractor,
                                                 draw_primitives_3d, image_to_rgb)


def _rgba(rgb):
    img = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    img.mutable_data[:, :, :3] = rgb
    img.mutable_data[:, :, 3] = 255
    return img


@pytest.fixture(scope="module")
def scene():
    st = stereo_head(width=320, height=240)
    faces = box_polygons((0.0, 0.0, 0.05), (0.12, 0.08, 0.1), yaw=0.5)
    table = [np.array([[-0.6, -0.4, 0], [0.6, -0.4, 0], [0.6, 0.4, 0], [-0.6, 0.4, 0]])]
    cols = [(90, 110, 90), (120, 40, 30), (220, 90, 60), (180, 70, 50), (160, 60, 40),
            (200, 80, 55), (140, 50, 35)]
    L = render_polygons(st.left, table + faces, cols)
    R = render_polygons(st.right, table + faces, cols)
    return st, L, R


def test_extractor_outputs_match_the_core(scene):
    st, L, R = scene
    sys_ = StereoPrimitiveExtractor(st)
    ctx = sys_.CreateDefaultContext()
    sys_.GetInputPort("left_color_image").FixValue(ctx, _rgba(L))
    sys_.GetInputPort("right_color_image").FixValue(ctx, _rgba(R))
    P2l = sys_.GetOutputPort("primitives_2d_left").Eval(ctx)
    P2r = sys_.GetOutputPort("primitives_2d_right").Eval(ctx)
    P3 = sys_.GetOutputPort("primitives_3d_W").Eval(ctx)
    assert isinstance(P2l, Primitives2D) and isinstance(P3, Primitives3D)
    l, r, P = extract_primitives_3d(L, R, st)
    assert len(P2l) == len(l) and len(P2r) == len(r) and len(P3) == len(P) > 10
    np.testing.assert_allclose(P3.X, P.X)
    assert P3.frame == "W"


def test_extractor_with_previous_images_gives_flow(scene):
    st, L, R = scene
    sys_ = StereoPrimitiveExtractor(st, use_previous=True)
    ctx = sys_.CreateDefaultContext()
    shifted_l = np.roll(L, 2, axis=1)
    shifted_r = np.roll(R, 2, axis=1)
    sys_.GetInputPort("left_color_image").FixValue(ctx, _rgba(shifted_l))
    sys_.GetInputPort("right_color_image").FixValue(ctx, _rgba(shifted_r))
    P0 = sys_.GetOutputPort("primitives_2d_left").Eval(ctx)
    assert np.all(P0.flow == 0)       # previous ports not connected: no flow
    sys_.GetInputPort("left_color_image_previous").FixValue(ctx, _rgba(L))
    sys_.GetInputPort("right_color_image_previous").FixValue(ctx, _rgba(R))
    P1 = sys_.GetOutputPort("primitives_2d_left").Eval(ctx)
    inner = np.all((P1.x > 30) & (P1.x < [290, 210]), axis=1)
    # at least the normal component of the flow (all an edge defines) is the shift's
    n = np.stack([-np.sin(P1.theta), np.cos(P1.theta)], axis=1)[inner]
    fn = np.sum(P1.flow[inner] * n, axis=1)
    assert np.median(np.abs(fn - n @ [2.0, 0.0])) < 0.15


def test_in_a_diagram_with_meshcat_drawing(scene):
    from pydrake.geometry import Meshcat
    st, L, R = scene
    builder = DiagramBuilder()
    src_l = builder.AddSystem(ConstantValueSource(AbstractValue.Make(_rgba(L))))
    src_r = builder.AddSystem(ConstantValueSource(AbstractValue.Make(_rgba(R))))
    ext = builder.AddSystem(StereoPrimitiveExtractor(st))
    meshcat = Meshcat()
    vis = builder.AddSystem(Primitives3DVisualizer(meshcat, "/primitives"))
    builder.Connect(src_l.get_output_port(), ext.GetInputPort("left_color_image"))
    builder.Connect(src_r.get_output_port(), ext.GetInputPort("right_color_image"))
    builder.Connect(ext.GetOutputPort("primitives_3d_W"), vis.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    diagram.ForcedPublish(ctx)
    assert meshcat.HasPath("/primitives")
    P = ext.GetOutputPort("primitives_3d_W").Eval(ext.GetMyContextFromRoot(ctx))
    assert draw_primitives_3d(meshcat, P) >= 1
    assert draw_primitives_3d(meshcat, Primitives3D.empty()) == 0
    html = meshcat.StaticHtml()
    assert len(html) > 1000


def test_bad_inputs(scene):
    st, L, R = scene
    with pytest.raises(InputError, match="StereoCalibration"):
        StereoPrimitiveExtractor(st.left)
    with pytest.raises(InputError):
        image_to_rgb(np.zeros((4, 4)))
    sys_ = StereoPrimitiveExtractor(st)
    ctx = sys_.CreateDefaultContext()
    sys_.GetInputPort("left_color_image").FixValue(ctx, _rgba(L))
    sys_.GetInputPort("right_color_image").FixValue(ctx, _rgba(R[:200]))
    with pytest.raises(InputError, match="differ"):
        sys_.GetOutputPort("primitives_3d_W").Eval(ctx)
