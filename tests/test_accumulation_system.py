"""Accumulator LeafSystem: fixed inputs per frame, forced updates, model output = the core's."""

import numpy as np

from pydrake.math import RigidTransform

from oac_drake.accumulation import accumulator as A
from oac_drake.systems.accumulator import Accumulator
from test_accumulation import synthetic_frames


def test_accumulator_system_matches_core():
    frames = list(synthetic_frames(8, seed=3))
    stereo = frames[0][4]
    sys_ = Accumulator(stereo)
    ctx = sys_.CreateDefaultContext()
    state = A.AccumulationState.empty()
    sizes = []
    for X_WO, P3, left, right, _, opening in frames:
        sys_.GetInputPort("primitives_3d_W").FixValue(ctx, P3)
        sys_.GetInputPort("primitives_2d_left").FixValue(ctx, left)
        sys_.GetInputPort("primitives_2d_right").FixValue(ctx, right)
        sys_.GetInputPort("X_WG").FixValue(ctx, RigidTransform(X_WO))
        sys_.GetInputPort("gripper.width_measured").FixValue(ctx, [opening])
        sys_.ExecuteForcedEvents(ctx)
        state, _ = A.accumulate_frame(state, X_WO, P3, left, right, stereo, opening=opening)
        sizes.append(len(sys_.GetOutputPort("object_model_O").Eval(ctx)))
    model = sys_.GetOutputPort("object_model_O").Eval(ctx)
    assert model.frame == "O"
    np.testing.assert_allclose(model.X, state.model().X)
    assert sys_.GetOutputPort("num_frames").Eval(ctx)[0] == 8
    # nothing is fixed before n = 5 predictions; then the model grows
    assert sizes[4] == 0 and sizes[-1] > 0
