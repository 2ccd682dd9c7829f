"""Benchmark: grasp outcome against the plant's physics settings (issue 23, "physics chosen by
measurement").

Each *setting* is a plant time step, a discrete contact approximation (``sap``, ``similar``,
``lagged``: all solved by Drake's SAP solver) and the finger pads' contact (``point``: boxes with
corner spheres; ``hydroelastic``: compliant pads, rigid hydroelastic objects, the scenario's
``finger_contact`` modulus, dissipation and margin). Every setting runs the same episodes:

* **reflex scenes** — the reflex benchmark's ``single`` (one built-in alone, cycling over
  ``--objects``) and ``clutter`` (``complex_clutter.yaml`` jittered) scenes, the OAC diagram with
  ``until="grasped"`` and ``--verify-frames`` verify frames (:func:`oac_drake.benchmarks.reflex.
  run_episode`);
* **birth scenes** — bench birth's objects (``--birth-objects``), a whole birth episode with
  ``--frames`` accumulation frames (:func:`oac_drake.benchmarks.birth.scene_text`), and the
  ``default`` scenario's birth (``oac-drake birth --scenario default``).

Per setting it reports: the **judged** rate (the robot's verdict), the **truly lifted** rate
(ground truth: the object between the jaws rose ≥ 5 cm, :func:`oac_drake.oac.episode.
lifted_object`, evaluation only), **false successes** (judged but nothing lifted; and those the
verify frames caught), the **born** rate and the model's fraction **within 5 mm** of the true
surface (births), how many episodes have the **same outcome** as the reference setting (judged,
truly lifted, the object, born) and the **same attempts** (EGA type and verdict of every
attempt), and the simulated, wall and CPU (``time.process_time``) seconds per episode. CPU
seconds are the figure to compare on a shared machine; wall seconds are reported with the load.

The reference is today's station (``--reference``, default ``2:sap:point``): it is always run.
Episode ``k`` of a scene draws from ``np.random.SeedSequence([seed, k])`` exactly as bench reflex
and bench birth do (the same scenes for every setting and any ``--workers``). Tune on
``--seed 0`` (development); the default 1000 is the evaluation seed (docs/benchmarks.md).

    oac-drake bench physics [--quick] [--time-steps 1,2,4,5,10,20]
                            [--approximations sap,similar,lagged] [--fingers point,hydroelastic]
                            [--settings 2:sap:point,10:lagged:point,...] [--reference 2:sap:point]
                            [--scenes single,clutter,birth] [--episodes N] [--clutter-episodes N]
                            [--objects ...] [--birth-objects ...] [--frames 36]
                            [--checkpoint FILE] [--seed S] [--workers N | --address ADDR]
                            [--json OUT] [--publish]

A long sweep can be resumed: with ``--checkpoint FILE`` the rows of each finished setting are
appended to FILE and episodes already there are not run again (their timings are those of the
run that made them).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments
from oac_drake.errors import InputError

APPROXIMATIONS = ("sap", "similar", "lagged")
FINGERS = ("point", "hydroelastic")
TIME_STEPS_MS = (1.0, 2.0, 4.0, 5.0, 10.0, 20.0)
REFERENCE = "2:sap:point"
#: per-episode keys that are timings (they differ between runs; everything else must not)
TIMING_KEYS = ("wall_seconds", "cpu_seconds")
#: the birth objects run by default (bench birth's objects that are born at the reference)
BIRTH_OBJECTS = ("block", "box", "can", "bowl", "plate")
SINGLE_OBJECTS = ("block", "box", "bottle", "cone", "can", "bowl")


@dataclass(frozen=True)
class Setting:
    """One physics setting: time step (s), discrete contact approximation, finger contact;
    optionally the accumulation's frame timing: ``turn`` (s, the shortest 5° turn:
    ``ExecutorConfig.min_turn_seconds``) and ``settle`` (s, ``BirthConfig.frame_settle_seconds``),
    None = the configs' defaults."""

    time_step: float
    approximation: str = "sap"
    finger: str = "point"
    turn: float | None = None
    settle: float | None = None

    @property
    def timing(self) -> str:
        return "" if self.turn is None else f"{self.turn:g}/{self.settle:g}"

    @property
    def label(self) -> str:
        t = f", frames {self.turn:g} + {self.settle:g} s" if self.turn is not None else ""
        return f"{self.time_step * 1000:g} ms {self.approximation} {self.finger}{t}"

    @property
    def key(self) -> str:
        t = f":{self.timing}" if self.turn is not None else ""
        return f"{self.time_step * 1000:g}:{self.approximation}:{self.finger}{t}"

    def config_changes(self) -> dict:
        """``OacConfig.with_`` changes of this setting's frame timing (empty: defaults)."""
        if self.turn is None:
            return {}
        return dict(executor__min_turn_seconds=float(self.turn),
                    birth__frame_settle_seconds=float(self.settle))

    def scenario_fields(self) -> dict:
        """The scenario fields of this setting (merged into an episode's YAML)."""
        out = dict(time_step=float(self.time_step),
                   discrete_contact_approximation=self.approximation)
        if self.finger == "hydroelastic":
            out.update(contact_model="hydroelastic_with_fallback",
                       finger_contact=dict(model="hydroelastic"))
        else:
            out.update(contact_model="point", finger_contact=dict(model="point"))
        return out


def parse_setting(text: str) -> Setting:
    """``"MS:APPROXIMATION:FINGER[:TURN/SETTLE]"`` (e.g. ``10:lagged:point`` or
    ``10:sap:point:0.25/0.1``; all but MS optional) → :class:`Setting`; :class:`InputError`
    naming what is wrong."""
    parts = text.strip().split(":")
    try:
        ms = float(parts[0])
    except ValueError:
        raise InputError(f"--settings: {text!r}: expected MS:APPROXIMATION:FINGER, e.g. "
                         f"10:lagged:point") from None
    approx = parts[1] if len(parts) > 1 else "sap"
    finger = parts[2] if len(parts) > 2 else "point"
    turn = settle = None
    if len(parts) > 3:
        try:
            turn, settle = (float(v) for v in parts[3].split("/"))
        except ValueError:
            raise InputError(f"--settings: {text!r}: the frame timing is TURN/SETTLE seconds, "
                             f"e.g. 0.25/0.1") from None
        if not (0.05 <= turn <= 2.0 and 0.0 <= settle <= 2.0):
            raise InputError(f"--settings: {text!r}: expected 0.05 <= TURN <= 2 and "
                             f"0 <= SETTLE <= 2 s")
    if not (0 < ms <= 20) or len(parts) > 4:
        raise InputError(f"--settings: {text!r}: the time step must be in (0, 20] ms")
    if approx not in APPROXIMATIONS:
        raise InputError(f"--settings: {text!r}: approximation must be one of "
                         f"{', '.join(APPROXIMATIONS)}")
    if finger not in FINGERS:
        raise InputError(f"--settings: {text!r}: finger contact must be one of "
                         f"{', '.join(FINGERS)}")
    return Setting(ms / 1000.0, approx, finger, turn, settle)


def with_physics(text: str, setting: Setting) -> str:
    """Scenario YAML ``text`` with the physics fields of ``setting``."""
    import yaml

    data = yaml.safe_load(text) or {}
    data.update(setting.scenario_fields())
    return yaml.safe_dump(data, sort_keys=False)


def _lifted(run) -> tuple[str | None, bool]:
    from oac_drake.oac.episode import lifted_object

    log = run.oac.logger()
    z0 = {n: p[2] for n, p in log.positions_at(0.0).items()}
    return lifted_object(run.oac, run.context, z0)


def physics_episode(task: dict) -> dict:
    """The task of the sweep: one episode (``task``: setting key, kind ``reflex``/``birth``,
    scene, episode, scene_yaml, max_attempts, verify_frames, frames) → its JSON row (timings
    under :data:`TIMING_KEYS`)."""
    from oac_drake.errors import PhysicsDiverged
    from oac_drake.scenario import scenario_from_string

    setting = parse_setting(task["setting"])
    text = with_physics(task["scene_yaml"], setting)
    t0, c0 = time.perf_counter(), time.process_time()
    row = dict(setting=setting.key, kind=task["kind"], scene=task["scene"],
               episode=task["episode"], object=task.get("object"), diverged=False)
    sc = scenario_from_string(text, f"<physics benchmark {task['scene']}>")
    try:
        row.update(_episode_row(task, setting, sc))
    except PhysicsDiverged as e:
        # the setting is too coarse for this scene: an episode that failed, not the sweep
        row.update(judged=False, born=None if task["kind"] == "reflex" else False,
                   within_5mm=None, coverage=None, truly_lifted=False, grasped=None,
                   outcome=str(e)[:200], attempts=[], reasons=[], false_successes=0,
                   sim_seconds=0.0, diverged=True)
    row.update(wall_seconds=round(time.perf_counter() - t0, 2),
               cpu_seconds=round(time.process_time() - c0, 2))
    return row


def _episode_row(task: dict, setting: Setting, sc) -> dict:
    from oac_drake.oac.config import OacConfig
    from oac_drake.oac.episode import run_episode

    row = {}
    if task["kind"] == "reflex":
        # bench reflex's episode (oac_drake.benchmarks.reflex.run_episode) with the setting's
        # config changes
        cfg = OacConfig().with_(explore__until="grasped", explore__max_attempts=task[
            "max_attempts"], explore__verify_frames=task["verify_frames"],
            **setting.config_changes())
        run = run_episode(sc, cfg, t_max=180.0, evaluate=False)
        res = run.result
        obj, lifted = _lifted(run) if res.mode == "grasped" else (None, False)
        row.update(judged=res.mode == "grasped", born=None, within_5mm=None, coverage=None)
    else:
        run = run_episode(sc, OacConfig().with_(explore__frames=task["frames"],
                                                **setting.config_changes()))
        res = run.result
        obj, lifted = _lifted(run) if res.born else (None, False)
        ev = run.evaluation
        row.update(judged=any(a.success and not a.false_success for a in res.attempts),
                   born=bool(res.born), within_5mm=ev.get("model_within_5mm_fraction"),
                   coverage=ev.get("coverage"),
                   model=0 if res.object_born is None else len(res.object_born.model))
    row.update(truly_lifted=bool(lifted), grasped=obj, outcome=res.outcome[:120],
               attempts=[[int(a.ega_type), bool(a.success), bool(a.false_success)]
                         for a in res.attempts],
               reasons=[a.reason[:60] for a in res.attempts],
               false_successes=int(sum(a.false_success for a in res.attempts)),
               sim_seconds=round(float(res.sim_seconds), 3))
    return row


def outcome_key(row: dict) -> tuple:
    """What must not change between settings: judged, truly lifted, the object, born."""
    return (row["judged"], row["truly_lifted"], row["grasped"], row["born"])


def attempts_key(row: dict) -> tuple:
    return tuple((t, s) for t, s, _ in row["attempts"])


def summarise(rows: list[dict], reference: str) -> dict:
    """Per-setting figures (module docstring), each episode compared with the reference's."""
    ref = {(r["scene"], r["episode"]): r for r in rows if r["setting"] == reference}
    ref_cpu = {k: r["cpu_seconds"] for k, r in ref.items()}
    out = {}
    for key in dict.fromkeys(r["setting"] for r in rows):
        eps = [r for r in rows if r["setting"] == key]
        reflex = [r for r in eps if r["kind"] == "reflex"]
        births = [r for r in eps if r["kind"] == "birth"]
        born = [r for r in births if r["born"]]
        within = [r["within_5mm"] for r in born if r["within_5mm"] is not None]
        pairs = [(r, ref[(r["scene"], r["episode"])]) for r in eps
                 if (r["scene"], r["episode"]) in ref]
        same = [outcome_key(a) == outcome_key(b) for a, b in pairs]
        same_att = [attempts_key(a) == attempts_key(b) for a, b in pairs]
        d_within = [abs(a["within_5mm"] - b["within_5mm"]) for a, b in pairs
                    if a["kind"] == "birth" and a["within_5mm"] is not None
                    and b["within_5mm"] is not None]
        common = [(a["within_5mm"], b["within_5mm"]) for a, b in pairs
                  if a["kind"] == "birth" and a["born"] and b["born"]
                  and a["within_5mm"] is not None and b["within_5mm"] is not None]
        cpu_pairs = [(a["cpu_seconds"], ref_cpu[(a["scene"], a["episode"])]) for a, _ in pairs]
        out[key] = dict(
            label=parse_setting(key).label, episodes=len(eps),
            reflex_episodes=len(reflex),
            judged_rate=float(np.mean([r["judged"] for r in reflex])) if reflex else None,
            truly_lifted_rate=(float(np.mean([r["truly_lifted"] for r in reflex]))
                               if reflex else None),
            judged_not_lifted=int(sum(r["judged"] and not r["truly_lifted"] for r in eps)),
            diverged=int(sum(bool(r.get("diverged")) for r in eps)),
            caught_false_successes=int(sum(r["false_successes"] for r in eps)),
            birth_episodes=len(births),
            born_rate=float(np.mean([r["born"] for r in births])) if births else None,
            mean_within_5mm=float(np.mean(within)) if within else None,
            min_within_5mm=float(np.min(within)) if within else None,
            max_within_change=float(np.max(d_within)) if d_within else None,
            # births born both here and at the reference: the model accuracy of each
            born_both=len(common),
            within_both=float(np.mean([a for a, _ in common])) if common else None,
            reference_within_both=float(np.mean([b for _, b in common])) if common else None,
            same_outcome=int(sum(same)), same_attempts=int(sum(same_att)), compared=len(pairs),
            differing=[f"{a['scene']}#{a['episode']}" for (a, _), s in zip(pairs, same) if not s],
            sim_seconds=float(np.mean([r["sim_seconds"] for r in eps])),
            wall_seconds=float(np.mean([r["wall_seconds"] for r in eps])),
            cpu_seconds=float(np.mean([r["cpu_seconds"] for r in eps])),
            cpu_ratio=(float(sum(a for a, _ in cpu_pairs) / sum(b for _, b in cpu_pairs))
                       if cpu_pairs and sum(b for _, b in cpu_pairs) > 0 else None))
    return out


def make_tasks(settings: list[Setting], scenes: list[str], episodes: int, clutter_episodes: int,
               objects, birth_objects, seed: int, max_attempts: int, verify_frames: int,
               frames: int) -> list[dict]:
    """Every (setting, episode) task; the scenes are bench reflex's and bench birth's."""
    from oac_drake.benchmarks import birth, reflex
    from oac_drake.sweep import task_rng

    base = []
    for scene in scenes:
        if scene in ("single", "clutter"):
            n = episodes if scene == "single" else clutter_episodes
            for k in range(n):
                text = reflex.scene_text(scene, k, task_rng(seed, k), objects)
                obj = (text.split("model: ")[1].split(",")[0] if scene == "single" else None)
                base.append(dict(kind="reflex", scene=scene, episode=k, object=obj,
                                 scene_yaml=text))
        elif scene == "default":
            from oac_drake.resources import scenario_path

            base.append(dict(kind="birth", scene="default", episode=0, object=None,
                             scene_yaml=scenario_path("default").read_text()))
        elif scene == "birth":
            for name in birth_objects:
                i = birth.ALL.index(name) if name in birth.ALL else len(birth.ALL)
                base.append(dict(kind="birth", scene=f"birth:{name}", episode=i, object=name,
                                 scene_yaml=birth.scene_text(name, i, seed)))
        else:
            raise InputError(f"--scenes: unknown scene {scene!r}; expected single, clutter, "
                             f"birth, default")
    return [dict(b, setting=s.key, max_attempts=max_attempts, verify_frames=verify_frames,
                 frames=frames) for s in settings for b in base]


def task_id(task: dict) -> str:
    """A task's identity in a checkpoint: its setting and everything its episode depends on."""
    import hashlib
    import json

    keys = ("setting", "kind", "scene", "episode", "scene_yaml", "max_attempts",
            "verify_frames", "frames")
    text = json.dumps({k: task.get(k) for k in keys}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_sweep(tasks: list[dict], settings: list[Setting], checkpoint: str | None, options: dict,
              run: Run | None = None, episode=None) -> list[dict]:
    """Run ``tasks`` one setting at a time (:func:`oac_drake.sweep.run_tasks`); with
    ``checkpoint`` (a JSON-lines file) every finished setting's rows are appended to it and rows
    already there (same :func:`task_id`) are not run again, so a long sweep can be stopped and
    resumed. ``episode``: the task function (default :func:`physics_episode`). Returns the rows
    in the order of ``tasks``."""
    import json
    from pathlib import Path

    from oac_drake.sweep import run_tasks

    done: dict[str, dict] = {}
    path = Path(checkpoint) if checkpoint else None
    if path is not None and path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                rec = json.loads(line)
                done[rec["task_id"]] = rec["row"]
    for s in settings:
        todo = [t for t in tasks if t["setting"] == s.key and task_id(t) not in done]
        if not todo:
            continue
        rows = run_tasks(episode or physics_episode, todo, desc=f"physics {s.label}", **options)
        if run is not None:
            run.record_sweep(s.key)
        for t, r in zip(todo, rows):
            done[task_id(t)] = r
        if path is not None:
            with path.open("a") as f:
                for t, r in zip(todo, rows):
                    f.write(json.dumps({"task_id": task_id(t), "row": r}) + "\n")
    return [done[task_id(t)] for t in tasks]


def _list(text: str) -> list[str]:
    return [t for t in text.split(",") if t]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench physics", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--time-steps", default=",".join(f"{t:g}" for t in TIME_STEPS_MS),
                    help="plant time steps (ms) of the grid")
    ap.add_argument("--approximations", default=",".join(APPROXIMATIONS))
    ap.add_argument("--fingers", default=",".join(FINGERS))
    ap.add_argument("--settings", default=None,
                    help="explicit settings MS:APPROXIMATION:FINGER,... instead of the grid")
    ap.add_argument("--reference", default=REFERENCE, help="the setting compared against")
    ap.add_argument("--scenes", default="single,clutter,birth,default",
                    help="single, clutter (reflex scenes), birth (bench birth's objects), "
                         "default (the default scenario's birth)")
    ap.add_argument("--episodes", type=int, default=6, help="episodes of the single scene")
    ap.add_argument("--clutter-episodes", type=int, default=3)
    ap.add_argument("--objects", default=",".join(SINGLE_OBJECTS),
                    help="objects cycled through in the single-object scene")
    ap.add_argument("--birth-objects", default=",".join(BIRTH_OBJECTS))
    ap.add_argument("--frames", type=int, default=36, help="accumulation frames of a birth")
    ap.add_argument("--max-attempts", type=int, default=6)
    ap.add_argument("--verify-frames", type=int, default=6)
    ap.add_argument("--checkpoint", default=None, metavar="FILE",
                    help="JSON lines of finished episodes: appended to after each setting, "
                         "episodes already in it are not run again (resume a long sweep)")
    ap.add_argument("--quick", action="store_true",
                    help="2 ms and 10 ms (sap, point), one single-object episode, the block's "
                         "birth with 12 frames")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    run = Run("physics", argv, args)
    reference = parse_setting(args.reference)
    if args.quick:
        settings = [reference, parse_setting("10:sap:point")]
        scenes, n_single, n_clutter = ["single", "birth"], 1, 0
        birth_objects, frames = ["block"], 12
    else:
        if args.settings:
            settings = [parse_setting(s) for s in _list(args.settings)]
        else:
            settings = [parse_setting(f"{t}:{a}:{f}") for f in _list(args.fingers)
                        for a in _list(args.approximations) for t in _list(args.time_steps)]
        settings = [reference] + [s for s in dict.fromkeys(settings) if s != reference]
        scenes, n_single, n_clutter = _list(args.scenes), args.episodes, args.clutter_episodes
        birth_objects, frames = _list(args.birth_objects), args.frames
    from oac_drake.sweep import sweep_options

    tasks = make_tasks(settings, scenes, n_single, n_clutter, _list(args.objects),
                       birth_objects, args.seed, args.max_attempts, args.verify_frames, frames)
    rows = run_sweep(tasks, settings, args.checkpoint, sweep_options(args), run)
    summ = summarise(rows, reference.key)
    print(f"{'setting':24s} {'judged':>6s} {'lifted':>6s} {'f.s.':>4s} {'div':>3s} "
          f"{'born':>5s} "
          f"{'<5mm':>5s} {'same':>7s} {'sim s':>6s} {'cpu s':>6s} {'wall s':>6s} {'cpu/ref':>7s}")

    def f(v, p=2):
        return "-" if v is None else f"{v:.{p}f}"

    for key, s in summ.items():
        print(f"{s['label']:24s} {f(s['judged_rate']):>6s} {f(s['truly_lifted_rate']):>6s} "
              f"{s['judged_not_lifted']:4d} {s['diverged']:3d} {f(s['born_rate']):>5s} "
              f"{f(s['mean_within_5mm']):>5s} "
              f"{s['same_outcome']:>3d}/{s['compared']:<3d} {s['sim_seconds']:6.1f} "
              f"{s['cpu_seconds']:6.1f} {s['wall_seconds']:6.1f} {f(s['cpu_ratio']):>7s}")
    print("judged / lifted: reflex episodes (robot's verdict / ground truth); f.s.: judged but "
          "not lifted; div: episodes whose physics diverged; born and <5mm: births; same: "
          "episodes whose outcome (judged, lifted, "
          f"object, born) equals the reference's ({reference.label}); seconds per episode")
    run.finish(dict(summary=summ, rows=rows, reference=reference.key,
                    settings=[s.key for s in settings], scenes=scenes, frames=frames,
                    seed_rule="reflex episode k: SeedSequence([seed, k]); birth object ALL[i]: "
                              "SeedSequence([seed, i])"),
               seeds=[[args.seed, t["episode"]] for t in tasks if t["setting"] == reference.key])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published physics result (docs/speed.md)."""
    def f(v, p=2):
        return "–" if v is None else f"{v:.{p}f}"

    ref = result["reference"]
    lines = ["| setting | judged | truly lifted | judged, not lifted | diverged | born | "
             "within 5 mm (mean / min) | same outcome as reference | same attempts | sim s | "
             "CPU s | wall s | CPU / reference |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, s in result["summary"].items():
        name = f"**{s['label']}** (reference)" if key == ref else s["label"]
        lines.append(f"| {name} | {f(s['judged_rate'])} | {f(s['truly_lifted_rate'])} | "
                     f"{s['judged_not_lifted']} | {s.get('diverged', 0)} | "
                     f"{f(s['born_rate'])} | "
                     f"{f(s['mean_within_5mm'])} / {f(s['min_within_5mm'])} | "
                     f"{s['same_outcome']}/{s['compared']} | {s['same_attempts']}/{s['compared']}"
                     f" | {s['sim_seconds']:.1f} | {s['cpu_seconds']:.1f} | "
                     f"{s['wall_seconds']:.1f} | {f(s['cpu_ratio'])} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
