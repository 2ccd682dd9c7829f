"""PoseEstimator LeafSystem (paper A §IV on paper E primitives) and the primitive adapter."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.geometry import se3
from oac_drake.perception.types import Primitives3D
from oac_drake.pose.primitives import fit_primitive_model, primitive_poses
from oac_drake.systems.pose_estimator import PoseEstimator

SIDE = 0.12  # a 12 cm square outline, one colour pair per edge
COLORS = np.array([[[0.1, 0.1, 0.1], [0.5, 0.2, 0.2], [0.9, 0.2, 0.2]],
                   [[0.1, 0.1, 0.1], [0.2, 0.5, 0.2], [0.2, 0.9, 0.2]],
                   [[0.1, 0.1, 0.1], [0.2, 0.2, 0.5], [0.2, 0.2, 0.9]],
                   [[0.1, 0.1, 0.1], [0.5, 0.5, 0.2], [0.9, 0.9, 0.2]]])


def _square_primitives(rng, X_WO, n_per_edge=40, clutter=0):
    h = SIDE / 2
    c = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]])
    X, D, C, P = [], [], [], []
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        u = rng.random(n_per_edge)[:, None]
        X.append(a + u * (b - a) + rng.normal(0, 0.002, (n_per_edge, 3)))
        d = np.tile((b - a) / np.linalg.norm(b - a), (n_per_edge, 1))
        d += rng.normal(0, 0.03, d.shape)
        col = np.tile(COLORS[i], (n_per_edge, 1, 1)) + rng.normal(0, 0.02, (n_per_edge, 3, 3))
        flip = rng.random(n_per_edge) < 0.5  # the extractor's tangent sign is arbitrary
        d[flip] *= -1
        col[flip] = col[flip][:, ::-1]  # flipping the tangent swaps left and right
        D.append(d)
        C.append(col)
        P.append(np.full(n_per_edge, np.pi / 2))
    X = np.concatenate([x for x in X if len(x)])
    prims = Primitives3D(X, np.concatenate(D), np.concatenate(P), np.concatenate(C),
                         np.ones(len(X)), np.full(len(X), 0.005), "O")
    prims = prims.transformed(X_WO, "W")
    if clutter:
        k = rng.integers(0, 4, clutter)
        cl = Primitives3D(rng.uniform([-0.3, -0.3, 0], [0.3, 0.3, 0.1], (clutter, 3)),
                          rng.normal(size=(clutter, 3)), np.full(clutter, np.pi / 2),
                          COLORS[k] + rng.normal(0, 0.02, (clutter, 3, 3)), np.ones(clutter),
                          np.full(clutter, 0.005), "W")
        prims = Primitives3D.concatenate([prims, cl])
    return prims


def test_primitive_poses_are_rigid_under_yaw_and_sign_free():
    rng = np.random.default_rng(0)
    prims = _square_primitives(rng, np.eye(4))
    p, q = primitive_poses(prims)
    X = RigidTransform(RollPitchYaw(0, 0, 0.7), [0.1, 0.2, 0.3]).GetAsMatrix4()
    p2, q2 = primitive_poses(prims.transformed(X, "W"))
    pe, qe = se3.compose(*se3.from_matrix(X), p, q)
    assert np.allclose(p2, pe) and np.all(qt.distance(q2, qe) < 1e-6)
    # flipping a tangent (and swapping its side colours) gives the same orientation
    flipped = Primitives3D(prims.X, -prims.direction, prims.phase, prims.color[:, ::-1],
                           prims.confidence, prims.length, "W")
    assert np.all(qt.distance(primitive_poses(flipped)[1], q) < 1e-6)


def test_pose_estimator_recovers_moved_object():
    rng = np.random.default_rng(1)
    X_ref = RigidTransform([0.5, 0.0, 0.02]).GetAsMatrix4()
    model = fit_primitive_model(_square_primitives(rng, X_ref), n_classes=4, levels=2, seed=0,
                                n_particles=150)
    X_true = RigidTransform(RollPitchYaw(0, 0, 0.9), [0.35, 0.15, 0.02])
    scene = _square_primitives(rng, X_true.GetAsMatrix4(), clutter=60)
    sys_ = PoseEstimator(model, X_WO_reference=RigidTransform(X_ref))
    ctx = sys_.CreateDefaultContext()
    sys_.GetInputPort("primitives_3d_W").FixValue(ctx, scene)
    X_WO = sys_.GetOutputPort("X_WO").Eval(ctx)
    assert isinstance(X_WO, RigidTransform)
    err_t = np.linalg.norm(X_WO.translation() - X_true.translation())
    err_r = np.degrees(X_WO.rotation().InvertAndCompose(X_true.rotation()).ToAngleAxis().angle())
    assert err_t < 0.005 and err_r < 3.0
    spread = sys_.GetOutputPort("spread").Eval(ctx)
    assert spread.shape == (3,) and 0 < spread[2] < 1.0
    # in a diagram, fed by a source of primitives
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(scene)))
    est = builder.AddSystem(PoseEstimator(model, X_WO_reference=X_ref))
    builder.Connect(src.get_output_port(), est.GetInputPort("primitives_3d_W"))
    builder.ExportOutput(est.GetOutputPort("X_WO"), "X_WO")
    diagram = builder.Build()
    X2 = diagram.GetOutputPort("X_WO").Eval(diagram.CreateDefaultContext())
    assert np.allclose(X2.GetAsMatrix4(), X_WO.GetAsMatrix4())


def test_pose_estimator_empty_input_and_bad_model():
    rng = np.random.default_rng(2)
    model = fit_primitive_model(_square_primitives(rng, np.eye(4)), n_classes=4, levels=1,
                                n_particles=150)
    sys_ = PoseEstimator(model)
    ctx = sys_.CreateDefaultContext()
    sys_.GetInputPort("primitives_3d_W").FixValue(ctx, Primitives3D.empty())
    assert np.allclose(sys_.GetOutputPort("X_WO").Eval(ctx).GetAsMatrix4(), np.eye(4))
    assert np.isinf(sys_.GetOutputPort("spread").Eval(ctx)[0])
    from oac_drake.pose.model import HierarchicalModel

    with pytest.raises(InputError, match="fitted"):
        PoseEstimator(HierarchicalModel())
    with pytest.raises(InputError, match="too few"):
        fit_primitive_model(Primitives3D.empty(), n_classes=4)
