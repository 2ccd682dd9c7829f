"""No knife edges: the README's scenarios are born under perturbations far below anything a user
controls (objects ±0.5 mm / ±0.5°, cameras ±0.5 mm — sub-pixel —, another seed). An outcome that
flips with rounding (another CPU, another BLAS) fails here; the 20-run figure is `oac-drake bench
robustness`."""

import numpy as np
import pytest


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["simple_plane", "default"])
def test_births_survive_tiny_perturbations(scenario):
    from oac_drake.benchmarks.robustness import perturbed_scenario, robustness_episode

    for k in range(2):
        rng = np.random.default_rng(np.random.SeedSequence([7, k]))
        row = robustness_episode(dict(scenario=scenario, run=k, t_max=400.0,
                                      scene_yaml=perturbed_scenario(scenario, rng)))
        assert row["born"], row


def test_perturbations_are_tiny_and_seeded():
    """perturbed_scenario moves objects and cameras by at most 0.5 mm / 0.5°, reproducibly."""
    import yaml

    from oac_drake.scenario import load_scenario

    base = load_scenario("default")
    a = yaml.safe_load(perturbed_scenario_text(3))
    assert a == yaml.safe_load(perturbed_scenario_text(3))
    assert a != yaml.safe_load(perturbed_scenario_text(4))
    for o, b in zip(a["objects"], base.objects):
        assert np.abs(np.asarray(o["position"][:2]) - np.asarray(b.position[:2])).max() <= 5e-4
        assert abs(o["rpy_deg"][2] - b.rpy_deg[2]) <= 0.5
    d = np.asarray(a["stereo"]["camera"]["position"]) - np.asarray(base.stereo.camera.position)
    assert np.abs(d).max() <= 5e-4 and np.abs(d).max() > 0


def perturbed_scenario_text(seed):
    from oac_drake.benchmarks.robustness import perturbed_scenario

    return perturbed_scenario("default", np.random.default_rng(seed))
