"""GngMemory LeafSystem: fixed input ports, evaluated outputs, learning through the simulator."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from oac_drake.errors import InputError
from oac_drake.memory.gng import GrowingNeuralGas
from oac_drake.memory.view_memory import Candidates, ViewMemory
from oac_drake.systems.gng_memory import GngMemory

COLOURS = {"red": (210, 40, 30), "green": (40, 190, 60), "yellow": (230, 210, 40)}


def _view(colour, deg, size=48):
    img = np.zeros((4 * size, 4 * size, 3), np.uint8)
    c = 2 * size
    cv2.ellipse(img, (c, c), (int(1.4 * size), int(0.8 * size)), deg, 0, 360, colour, -1,
                cv2.LINE_AA)
    cv2.circle(img, (c + size // 2, c), size // 4, (255, 255, 255), -1)
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)


def _rgba(rgb):
    im = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    im.mutable_data[:, :, :3] = rgb
    im.mutable_data[:, :, 3] = 255
    return im


def _small_memory():
    return ViewMemory(gng=GrowingNeuralGas(e_max=2000.0, r=400.0, random_state=0))


def test_recall_mode_outputs_candidates():
    images, labels = [], []
    for name, col in COLOURS.items():
        for deg in range(0, 180, 30):
            images.append(_view(col, deg))
            labels.append(name)
    mem = _small_memory().fit(images, labels, sorted(COLOURS))
    sys = GngMemory(mem, mode="recall")
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("color_image").FixValue(ctx, _rgba(_view(COLOURS["green"], 45)))
    out = sys.GetOutputPort("candidates").Eval(ctx)
    assert isinstance(out, Candidates)
    assert "green" in out.objects and out.activations.sum() == pytest.approx(1.0)
    sys.GetInputPort("color_image").FixValue(ctx, _rgba(_view(COLOURS["red"], 100)))
    assert "red" in sys.GetOutputPort("candidates").Eval(ctx).objects


def test_learning_mode_collects_views_then_recalls():
    sys = GngMemory(_small_memory(), mode="learn", period=0.1)
    ctx = sys.CreateDefaultContext()
    assert sys.GetOutputPort("candidates").Eval(ctx).node == -1      # nothing learnt yet
    sim = Simulator(sys, ctx)
    t = 0.0
    for name, col in COLOURS.items():
        for deg in (0, 40, 80, 120):
            sys.GetInputPort("color_image").FixValue(ctx, _rgba(_view(col, deg)))
            sys.GetInputPort("object_label").FixValue(ctx, name)
            t += 0.1
            sim.AdvanceTo(t - 0.05)
    images, labels = sys.collected_views(ctx)
    assert len(images) == 12 and labels.count("yellow") == 4
    mem = sys.learn(ctx)
    assert sys.mode == "recall" and mem.object_names == sorted(COLOURS)
    sys.GetInputPort("color_image").FixValue(ctx, _rgba(_view(COLOURS["yellow"], 60)))
    assert "yellow" in sys.GetOutputPort("candidates").Eval(ctx).objects


def test_bad_arguments():
    with pytest.raises(InputError, match="mode"):
        GngMemory(mode="sleep")
    sys = GngMemory(_small_memory(), mode="learn")
    with pytest.raises(InputError, match="at least 2"):
        sys.learn(sys.CreateDefaultContext())
