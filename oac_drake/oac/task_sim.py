"""Planning-level evaluation: both arms execute in a symbolic/geometric simulation of the truth.

No robot, no Drake: the true world (:class:`~oac_drake.oac.task_families.TrueWorld`) changes
only by the rules below, and the robot sees it only through :func:`~oac_drake.oac.
task_families.belief_of` (pose noise, its learned models). What it shows is whether the plans
reach the goal — whether the domain's choices make a difference — not whether the arm can do
the motions (that is the robot mode of ``bench tasks``).

Rules of the truth (:func:`execute`):

* **pick** with a learned grasp at the *believed* pose (``X_WG = X_WO_belief · X_OG``) works
  when nothing stands on the object, the PG 70's boxes (swept back along the approach) stay
  above the table and contain none of the neighbours' true surface points, at least five of the
  object's own true points lie between the pads, and the grasp is not one the scene makes slip;
* **place** puts the object at the spot as the robot would (:func:`~oac_drake.cognition.
  task_state.place_pose`: its true footprint centred, turned so its long side lies along the
  spot's); it stands there when the spot is free and its true footprint fits, else it ends
  tilted on the spot's rim (not in);
* **stack** puts it on the support's true top face; it stands when the support is clear and
  its true bottom face fits that top face (the same rule as the belief's, on the true boxes),
  else it falls beside the support, on its side;
* the scene's knock-over happens after the given number of successful put-downs.

Arms: **planner** — plan (:func:`~oac_drake.cognition.task_planning.plan_request`), execute a
step, look (a new belief), check the step's effect and that nothing else moved by more than
``moved_tol``; on any failure re-plan from the new belief with the failure excluded
(:func:`~oac_drake.cognition.task_planning.replan`). **fixed-order** — the baseline's steps
from the first belief, each pick re-localising its object when it is within 6 cm of where it was
believed (as the supervisor does) and falling back to the object's next reachable grasps; no
re-planning.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.cognition.task_planning import (Plan, PlanningRequest, fixed_order_steps,
                                               plan_request, replan)
from oac_drake.cognition.task_state import (Box, Failure, GeometryParams, bottom_face,
                                            can_stand_on, footprint, grasp_check, locate,
                                            place_pose, spot_occupant, top_face)
from oac_drake.oac.task_families import (TaskScene, TrueWorld, belief_of, goal_holds,
                                         knock_over, lying, scene_world)

RELOCALISE_RADIUS = 0.06


@dataclass
class ArmRun:
    """One arm on one scene: goal reached (truth), why not, the plans made (planner arm),
    the failures seen, steps executed, whether the knock-over happened."""

    arm: str
    reached: bool = False
    why: str = ""
    plans: list = field(default_factory=list)
    failures: list = field(default_factory=list)
    steps: int = 0
    knocked: str = ""
    log: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return dict(arm=self.arm, reached=self.reached, why=self.why, steps=self.steps,
                    knocked=self.knocked, failures=list(self.failures),
                    replans=max(0, len(self.plans) - 1),
                    plans=[dict(serial=p.serial, solved=p.solved, validated=p.validated,
                                validation=p.validation, reason=p.reason, planner=p.planner,
                                steps=len(p.steps), actions=list(p.actions))
                           for p in self.plans], log=list(self.log))


# ------------------------------------------------------------------------------ the truth
def _pad_box(opening: float) -> Box:
    return Box(np.zeros(3), np.eye(3), np.array([0.01, max(opening, 0.0) / 2,
                                                 pg70.PAD_DEPTH / 2]))


def _gripper_hits(world: TrueWorld, X_WG: np.ndarray, opening: float, name: str,
                  p: GeometryParams) -> str:
    """What the gripper (swept along the approach) truly hits: "table", a neighbour, or ""."""
    c = p.approach_clearance
    Xi = np.linalg.inv(X_WG)
    for b in pg70.gripper_boxes_G(opening):
        lo = b.center_G - b.half_extents - np.array([0.0, 0.0, c])
        hi = b.center_G + b.half_extents
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        if float((corners @ X_WG[:3, :3].T + X_WG[:3, 3])[:, 2].min()) < -p.table_tol:
            return "the table"
        for n in world.poses:
            if n == name or n == world.holding:
                continue
            q = world.points_W(n) @ Xi[:3, :3].T + Xi[:3, 3]
            if np.any(np.all((q >= lo) & (q <= hi), axis=1)):
                return n
    return ""


def _on_top_of(world: TrueWorld, name: str, p: GeometryParams) -> str:
    from oac_drake.oac.task_families import _on

    return next((n for n in world.poses if n != name and _on(world, n, name, p)), "")


def execute(world: TrueWorld, step, X_WG: np.ndarray | None, opening: float, slips: set,
            rng, p: GeometryParams = GeometryParams()) -> tuple[bool, str]:
    """Carry out ``step`` in the truth (module docstring); (worked, what happened)."""
    name = step.object_id
    if step.action == "pick":
        if world.holding:
            return False, f"the hand holds {world.holding}"
        top = _on_top_of(world, name, p)
        if top:
            return False, f"{top} stands on {name}"
        if X_WG[2, 2] > p.approach_up_max:
            return False, "approach from below"
        hit = _gripper_hits(world, X_WG, opening, name, p)
        if hit:
            return False, f"the gripper hits {hit}"
        Xi = np.linalg.inv(X_WG)
        q = world.points_W(name) @ Xi[:3, :3].T + Xi[:3, 3]
        pad = _pad_box(opening)
        if int(np.sum(np.all(np.abs(q) <= pad.half, axis=1))) < 5:
            return False, "the jaws close on nothing"
        if (name, step.grasp_index) in slips:
            slips.discard((name, step.grasp_index))
            return False, "the grasp slipped"
        world.holding = name
        return True, "picked"
    if world.holding != name:
        return False, f"{name} is not in the hand"
    world.holding = ""
    X = world.poses[name]
    body = world.body(name)
    base = bottom_face(body, p).center
    if step.action == "place":
        d = next(x for x in world.destinations if x.name == step.destination)
        moved = place_pose(body, d.spots[step.spot], d.spot_size)
        world.poses[name] = moved
        others = world.state()
        occupied = spot_occupant(_without(others, name), d, step.spot) is not None
        fits = bool(np.all(footprint(world.body(name)) <= np.sort(np.asarray(d.spot_size))))
        if occupied or not fits or not bottom_face(world.body(name), p).flat:
            world.poses[name] = _tilted(moved, world.models[name])
            return False, ("the spot is taken" if occupied else "it does not fit the spot") \
                + ": it rests tilted on the rim"
        return True, f"put at {d.name} spot {step.spot}"
    # stack
    b = step.on_object
    tf = top_face(world.body(b), p)
    clear = not _on_top_of(world, b, p) and world.holding != b
    ok = clear and can_stand_on(body, world.body(b), p)
    if ok:
        moved = np.array(X, float)
        moved[:3, 3] += np.r_[tf.center[:2], tf.center[2]] - base
        world.poses[name] = moved
        return True, f"stacked on {b}"
    away = tf.center[:2] - np.array([0.0, -0.45])
    away /= max(np.linalg.norm(away), 1e-9)
    Y = lying(X, world.models[name], float(rng.uniform(0, 180)))
    Y[:2, 3] += tf.center[:2] + 0.09 * away - bottom_face(world.body(name), p).center[:2]
    world.poses[name] = Y
    return False, f"it cannot stand on {b}: it falls beside it"


def _without(state, name):
    from dataclasses import replace

    return replace(state, objects=tuple(o for o in state.objects if o.id != name),
                   holding="")


def _tilted(X: np.ndarray, model: str, deg: float = 30.0) -> np.ndarray:
    a = np.deg2rad(deg)
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Y = np.array(X, float)
    Y[:3, :3] = R @ Y[:3, :3]
    Y[2, 3] += 0.02
    return Y


def _apply_knock(scene: TaskScene, world: TrueWorld, start: dict, run: ArmRun) -> None:
    """The scene's knock-over: of its object if untouched, else of the untouched knockable
    object nearest to it (none left: nothing happens)."""
    from oac_drake.oac.task_families import KNOCKABLE

    k = scene.knock
    untouched = [n for n in world.poses if n != world.holding and world.models[n] in KNOCKABLE
                 and np.allclose(world.poses[n], start[n])]
    if not untouched:
        run.log.append("experiment: nothing left to knock over")
        return
    victim = k.object if k.object in untouched else min(
        untouched, key=lambda n: np.linalg.norm(start[n][:2, 3] - start[k.object][:2, 3]))
    world.poses[victim] = knock_over(world.poses[victim], world.models[victim], k)
    run.knocked = victim
    run.log.append(f"experiment: {victim} knocked over")


# ------------------------------------------------------------------------------ the arms
def _bases(state) -> dict:
    return {o.id: bottom_face(o, state.params).center for o in state.objects
            if o.id != state.holding}


def run_planner(scene: TaskScene, rng, max_replans: int = 8, max_steps: int = 60,
                moved_tol: float = 0.02) -> ArmRun:
    """The planner arm (module docstring)."""
    world = scene_world(scene)
    start = {n: X.copy() for n, X in world.poses.items()}
    slips = set(scene.slips)
    run = ArmRun("planner")
    belief = belief_of(world, rng)
    plan = plan_request(PlanningRequest(1, belief, scene.goal))
    run.plans.append(plan)
    excluded, places, k = (), 0, 0
    while plan.solved and k < len(plan.steps) and run.steps < max_steps:
        step = plan.steps[k]
        X_WG, opening = None, 0.0
        if step.action == "pick":
            o = belief.get(step.object_id)
            g = next(x for x in o.grasps if x.index == step.grasp_index)
            X_WG, opening = o.X_WO @ g.X_OG, g.opening
        ok, what = execute(world, step, X_WG, opening, slips, rng)
        run.steps += 1
        run.log.append(f"{step}: {what}")
        if ok and step.action in ("place", "stack"):
            places += 1
            if scene.knock is not None and places == scene.knock.after_places:
                _apply_knock(scene, world, start, run)
        new = belief_of(world, rng)
        failure, why = None, ""
        if not ok:
            failure = (Failure("grasp", step.object_id, step.grasp_index, note=what)
                       if step.action == "pick" else
                       Failure("placement", step.object_id, destination=step.destination,
                               spot=step.spot, note=what) if step.action == "place" else
                       Failure("stack", step.object_id, on_object=step.on_object, note=what))
        elif step.action in ("place", "stack"):
            loc = locate(new).get(step.object_id)
            seen = (loc is not None and ((step.action == "place" and loc.destination ==
                                          step.destination and loc.spot == step.spot) or
                                         (step.action == "stack" and
                                          loc.on_object == step.on_object)))
            if not seen:
                failure = Failure("placement" if step.action == "place" else "stack",
                                  step.object_id, destination=step.destination, spot=step.spot,
                                  on_object=step.on_object, note="not seen where it was put")
        before, after = _bases(belief), _bases(new)
        moved = sorted(n for n in after if n in before and n != step.object_id
                       and np.linalg.norm(after[n][:2] - before[n][:2]) > moved_tol)
        if moved:
            why = f"{', '.join(moved)} moved since the last look"
        belief = new
        if failure is None and not moved:
            k += 1
            continue
        if failure is not None:
            run.failures.append(str(failure))
        if len(run.plans) > max_replans:
            run.why = "too many re-plans"
            break
        plan, reason = replan(belief, scene.goal, failure, excluded, len(run.plans) + 1,
                              why=why)
        excluded += (failure,) if failure is not None else ()
        run.plans.append(plan)
        run.log.append(reason)
        k = 0
    if not plan.solved:
        run.why = plan.reason
    run.reached, what = goal_holds(scene, world)
    run.why = run.why or what
    return run


def run_fixed_order(scene: TaskScene, rng, max_attempts: int = 6) -> ArmRun:
    """The fixed-order loop (module docstring)."""
    world = scene_world(scene)
    start = {n: X.copy() for n, X in world.poses.items()}
    slips = set(scene.slips)
    run = ArmRun("fixed-order")
    belief = belief_of(world, rng)
    steps = fixed_order_steps(belief, scene.goal)
    run.plans.append(plan_request(PlanningRequest(1, belief, scene.goal, mode="fixed-order")))
    held, places = "", 0
    for step in steps:
        if step.action == "pick":
            seen = belief_of(world, rng)
            o = belief.get(step.object_id)
            now = seen.get(step.object_id)
            c0, c1 = bottom_face(o).center, bottom_face(now).center
            if np.linalg.norm(c1[:2] - c0[:2]) <= RELOCALISE_RADIUS:
                o = now                              # looked again before the pick
            st = seen.with_pose(o.id, o.X_WO)
            order = [g for g in o.grasps if g.index == step.grasp_index] + [
                g for g in o.grasps if g.index != step.grasp_index]
            order = [g for g in order if grasp_check(st, o, g, others=()).reachable]
            held = ""
            for g in order[:max_attempts]:
                ok, what = execute(world, step, o.X_WO @ g.X_OG, g.opening, slips, rng)
                run.steps += 1
                run.log.append(f"pick {o.id} with grasp {g.index}: {what}")
                if ok:
                    held = o.id
                    break
            continue
        if held != step.object_id:
            continue
        ok, what = execute(world, step, None, 0.0, slips, rng)
        run.steps += 1
        run.log.append(f"{step}: {what}")
        held = ""
        if ok:
            places += 1
            if scene.knock is not None and places == scene.knock.after_places:
                _apply_knock(scene, world, start, run)
    run.reached, run.why = goal_holds(scene, world)
    return run


def second_planner_agrees(plan: Plan) -> bool | None:
    """Whether Fast Downward, on the plan's own PDDL texts, also finds a plan exactly when
    pyperplan did (None: not installed, or no problem text)."""
    from oac_drake.cognition.plan_check import second_planner

    if not plan.problem_pddl:
        return None
    found, _, _ = second_planner(plan.domain_pddl, plan.problem_pddl)
    return None if found is None else bool(found) == bool(plan.solved)


def evaluate_scene(scene: TaskScene, seed: int, second: bool = True) -> dict:
    """Both arms on ``scene`` (the same belief noise stream for each: ``seed``) → figures."""
    p = run_planner(scene, np.random.default_rng([int(seed), 1]))
    f = run_fixed_order(scene, np.random.default_rng([int(seed), 1]))
    return dict(family=scene.family, seed=scene.seed, description=scene.description,
                goal=scene.goal or "default", bin_capacity=scene.bin_capacity,
                objects=scene.names, planner=p.as_dict(), fixed_order=f.as_dict(),
                second_planner_agrees=second_planner_agrees(p.plans[0]) if second else None)
