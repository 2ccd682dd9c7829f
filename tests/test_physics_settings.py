"""The station's physics settings: scenario fields → the plant's config and the pads' contact;
bad values are clear errors; a block is still grasped and lifted at the default setting; the
physics benchmark's bookkeeping (settings, comparison with the reference)."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.errors import InputError, ScenarioError
from oac_drake.scenario import scenario_from_string

BLOCK = "objects:\n  - {name: block, model: block, position: [0.02, 0.0, 0.0], rpy_deg: [0, 0, 30]}\n"


def _plant(station):
    return station.GetSubsystemByName("plant"), station.GetSubsystemByName("scene_graph")


def test_scenario_physics_fields_reach_the_plant():
    """time_step, discrete_contact_approximation and contact_model of the YAML are the plant's;
    the defaults are the documented ones."""
    from pydrake.multibody.plant import ContactModel, DiscreteContactApproximation

    from oac_drake.station import build_station
    from oac_drake.station.contact import plant_config

    default = scenario_from_string(BLOCK)
    cfg = plant_config(default)
    assert (cfg.time_step, cfg.discrete_contact_approximation, cfg.contact_model,
            cfg.sap_near_rigid_threshold) == (default.time_step, default.discrete_contact_approximation,
                                              "point", 0.0)
    sc = scenario_from_string(BLOCK + "time_step: 0.005\ndiscrete_contact_approximation: lagged\n"
                              "contact_model: hydroelastic_with_fallback\n")
    station, info = build_station(sc, cameras=False)
    plant, _ = _plant(station)
    assert plant.time_step() == pytest.approx(0.005) and info.time_step == pytest.approx(0.005)
    assert plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kLagged
    assert plant.get_contact_model() == ContactModel.kHydroelasticWithFallback


def test_hydroelastic_fingers_make_the_pads_compliant_and_the_objects_rigid():
    """finger_contact.model: hydroelastic gives both pads compliant hydroelastic properties
    (the scenario's modulus, dissipation, margin), removes the pads' corner spheres and makes
    the objects' collision shapes (not their support spheres) rigid hydroelastic; point fingers
    leave every geometry without hydroelastic properties."""
    from oac_drake.station import build_station

    def geometry_props(sc):
        station, _ = build_station(sc, cameras=False)
        plant, sg = _plant(station)
        insp = sg.model_inspector()
        out = {}
        for inst_name in ("pg70", "block"):
            inst = plant.GetModelInstanceByName(inst_name)
            for b in plant.GetBodyIndices(inst):
                for gid in plant.GetCollisionGeometriesForBody(plant.get_body(b)):
                    props = insp.GetProximityProperties(gid)
                    out[(inst_name, gid, insp.GetName(gid).split("::")[-1])] = props
        return out

    point = geometry_props(scenario_from_string(BLOCK))
    assert not any(p is not None and p.HasGroup("hydroelastic") for p in point.values())
    assert sum(n.startswith("pad_point_") for _, _, n in point) == 8
    hydro = geometry_props(scenario_from_string(
        BLOCK + "contact_model: hydroelastic_with_fallback\nfinger_contact: {model: hydroelastic, "
                "hydroelastic_modulus: 2.0e6, hunt_crossley_dissipation: 30.0, margin: 2.0e-4}\n"))
    pads = [p for (i, _, n), p in hydro.items() if n == "pad_collision"]
    assert len(pads) == 2
    for p in pads:
        assert p.GetProperty("hydroelastic", "hydroelastic_modulus") == pytest.approx(2.0e6)
        assert p.GetProperty("hydroelastic", "margin") == pytest.approx(2.0e-4)
        assert p.GetProperty("material", "hunt_crossley_dissipation") == pytest.approx(30.0)
    assert not any(n.startswith("pad_point_") and p is not None for (i, _, n), p in hydro.items())
    block = {n: p for (i, _, n), p in hydro.items() if i == "block"}
    assert all(p.HasGroup("hydroelastic") for n, p in block.items() if n.startswith("collision"))
    assert not any(p.HasGroup("hydroelastic") for n, p in block.items() if n.startswith("support"))


@pytest.mark.parametrize("text, match", [
    ("discrete_contact_approximation: tamsi", r"discrete_contact_approximation: expected one of "
                                              r"sap, similar, lagged"),
    ("discrete_contact_approximation: 3", r"discrete_contact_approximation: expected a string"),
    ("finger_contact: {model: soft}", r"finger_contact\.model: expected 'point' or 'hydroelastic'"),
    ("finger_contact: {model: hydroelastic}", r"finger_contact\.model: 'hydroelastic' fingers "
                                              r"need contact_model: hydroelastic_with_fallback"),
    ("contact_model: hydroelastic_with_fallback\nfinger_contact: {margin: -0.001}",
     r"finger_contact\.margin: expected a number in \[0, 0\.005\]"),
    ("finger_contact: {hydroelastic_modulus: 0}", r"finger_contact\.hydroelastic_modulus"),
    ("finger_contact: {stiffness: 3}", r"finger_contact\.stiffness: unknown field"),
    ("time_step: 0.03", r"time_step: expected a number in \(0, 0\.02\]"),
])
def test_bad_physics_fields_name_the_file_and_field(text, match):
    with pytest.raises(ScenarioError, match=match) as e:
        scenario_from_string(BLOCK + text + "\n", source="bad.yaml")
    assert "bad.yaml" in str(e.value)


def test_block_is_grasped_and_lifted_at_the_default_setting():
    """At the station's default physics (docs/station.md), a scripted top-down grasp closes on
    the 50 mm block at its width, lifts it ≥ 8.5 cm with the hand and still holds it; the same
    at a time step 10 % longer (the outcome does not hang on the exact step)."""
    from stationkit import driven

    from oac_drake.oac.station_episode import scripted_grasp
    from oac_drake.station.builder import build_station
    from oac_drake.station.planning import grasp_and_lift_plan

    for factor in (1.0, 1.1):
        sc = scenario_from_string(BLOCK)
        sc.time_step *= factor
        egas, width = scripted_grasp(sc, "block")
        _, info = build_station(sc, cameras=False)
        arm, w = grasp_and_lift_plan(info.ik, info.q_home, egas.X_WG[0], lift=0.1)
        log = driven(sc, arm, w).logger
        k_closed = log.index_at(arm.end_time() - 1.3)
        z = np.array(log.positions)[:, 0, 2]
        assert abs(log.width[k_closed] - 0.05) < 0.003, factor
        assert z[-1] - z[k_closed] > 0.085, factor
        assert abs(log.width[-1] - 0.05) < 0.003, factor


def test_physics_benchmark_settings_and_comparison():
    """Settings parse from MS:APPROXIMATION:FINGER (clear errors otherwise) into scenario
    fields; the summary compares each episode with the reference's and counts a flipped
    outcome, a false success and the CPU ratio."""
    from oac_drake.benchmarks.physics import parse_setting, summarise, with_physics

    s = parse_setting("10:lagged:hydroelastic")
    assert (s.time_step, s.approximation, s.finger) == (0.01, "lagged", "hydroelastic")
    sc = scenario_from_string(with_physics(BLOCK, s))
    assert (sc.time_step, sc.discrete_contact_approximation, sc.contact_model,
            sc.finger_contact.model) == (0.01, "lagged", "hydroelastic_with_fallback",
                                         "hydroelastic")
    t = parse_setting("10:sap:point:0.25/0.1")
    assert t.config_changes() == dict(executor__min_turn_seconds=0.25,
                                      birth__frame_settle_seconds=0.1)
    assert parse_setting(t.key) == t and parse_setting("2").config_changes() == {}
    for bad in ("fast", "30:sap", "5:tamsi", "5:sap:soft", "5:sap:point:fast", "5:sap:point:0/9"):
        with pytest.raises(InputError, match="--settings"):
            parse_setting(bad)

    def row(setting, ep, judged, lifted, cpu, kind="reflex", born=None, within=None):
        return dict(setting=setting, kind=kind, scene="s", episode=ep, judged=judged,
                    truly_lifted=lifted, grasped="block" if lifted else None, born=born,
                    within_5mm=within, attempts=[[4, judged, False]], false_successes=0,
                    sim_seconds=10.0, wall_seconds=cpu, cpu_seconds=cpu)

    rows = [row("2:sap:point", 0, True, True, 10.0), row("2:sap:point", 1, False, False, 10.0),
            row("10:sap:point", 0, True, False, 2.0), row("10:sap:point", 1, False, False, 3.0)]
    out = summarise(rows, "2:sap:point")
    assert out["2:sap:point"]["same_outcome"] == 2 and out["2:sap:point"]["cpu_ratio"] == 1.0
    fast = out["10:sap:point"]
    assert fast["same_outcome"] == 1 and fast["differing"] == ["s#0"]
    assert fast["judged_not_lifted"] == 1 and fast["cpu_ratio"] == pytest.approx(0.25)


def fake_episode(task: dict) -> dict:
    """A stand-in physics episode for the checkpoint test (module level: importable)."""
    return dict(setting=task["setting"], scene=task["scene"], episode=task["episode"],
                value=len(task["scene_yaml"]))


def test_physics_sweep_resumes_from_its_checkpoint(tmp_path):
    """With a checkpoint, finished episodes are written per setting and not run again: a
    second sweep over more settings runs only the new ones and returns every row in task
    order."""
    from oac_drake.benchmarks.physics import parse_setting, run_sweep

    a, b = parse_setting("2:sap:point"), parse_setting("10:sap:point:0.25/0.1")
    base = [dict(kind="reflex", scene="single", episode=k, scene_yaml="x" * k) for k in range(3)]
    tasks = lambda settings: [dict(t, setting=s.key) for s in settings for t in base]
    ck = tmp_path / "ck.jsonl"
    opts = dict(workers=1, progress=False)
    first = run_sweep(tasks([a]), [a], str(ck), opts, episode=fake_episode)
    assert len(ck.read_text().splitlines()) == 3
    second = run_sweep(tasks([a, b]), [a, b], str(ck), opts, episode=fake_episode)
    assert len(ck.read_text().splitlines()) == 6          # only b's three were run
    assert second[:3] == first and [r["setting"] for r in second[3:]] == [b.key] * 3
    assert [r["episode"] for r in second] == [0, 1, 2, 0, 1, 2]
