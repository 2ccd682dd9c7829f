"""Task families of ``bench tasks``: seeded scenes, their goals and ground-truth goal checks.

Each generator draws a :class:`TaskScene` from ``(seed, family)``: a
:class:`~oac_drake.scenario.Scenario` (built-in objects at given positions and yaws in the start
area, so the robot mode can build the station), the user's PDDL goal ("" = the default goal,
every known object in the bin within capacity, the rest to the tray), the bin's capacity, and
what the experiment does to the scene mid-plan. The families:

* ``capacity`` — clear into a bin of capacity k: k large objects (box, book, mug: they do
  not fit the tray's 7 × 7 cm compartments) and 1–3 small ones (block, can); only the large ones
  in the bin reaches the goal;
* ``stack`` — stack by size: a tower of three (plate, box, book, block, in that order from the
  bottom, any three), goal ``(and (on top middle) (on middle bottom))``;
* ``blocked`` — a block in a ring of four neighbours (blocks, books) 6–12 mm away, so that each of
  its learned grasps collides with two opposite neighbours; goal ``(in target bin)``: "fetch
  me that block" — only the target is asked for, so its neighbours must be moved out of the
  way first (to the tray or a free table spot) because of what the robot knows of their
  shapes and poses, not because the goal names them;
* ``blocked_all`` — the same scenes with the default goal (every object stored): the
  neighbours are moved anyway, so a list order that happens to put one pair of them first
  frees the target too (the loop's chance is about one half);
* ``failure`` — three or four objects apart; after the first object is put down, the experiment
  knocks one of the untouched blocks or books over (on its side, 4–7 cm away; a fallen can
  is left out: its learned box turns about its axis with the pose estimate and no box grasp
  of it is then reachable — a limit of box grasps), and one object's best grasp
  slips once; default goal.

The ground truth (:class:`TrueWorld`: true poses, true boxes from the objects' meshes, dense
surface points) is for the evaluation and the symbolic execution only — never for a decision of
the robot. :func:`goal_holds` checks a goal on it. The robot's side is :func:`learned_model`:
what the robot learned of each built-in object at its birth, here its MVBB leaf boxes (paper C,
fit-and-split on points of the object's surface) and the valid box grasps (best ε first).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from oac_drake.cognition.task_state import (Box, GeometryParams, GraspBelief, ObjectBelief,
                                            START_AREA, TaskState, bottom_face,
                                            default_destinations, footprint, top_face)
from oac_drake.errors import InputError

#: new families go at the end: a family's scene seeds follow its index (bench tasks)
FAMILIES = ("capacity", "stack", "blocked", "failure", "blocked_all")
LARGE = ("box", "book", "mug")
SMALL = ("block", "can")
LADDER = ("plate", "box", "book", "block")          # bottom → top: each stands on the one before
KNOCKABLE = ("block", "book")   # boxes: they fall on a face and still fit a bin spot
#: at most this many learned grasps per object, best ε first. 12 left the block with one grasp
#: from above (the rest from the sides and below, unusable while it stands), so a neighbour of
#: the blocked target was itself blocked and 10 of 15 blocked scenes had no plan (tasks.json at
#: seed 1000); every valid box grasp of the built-in objects (at most 72, the plate) is kept
MAX_GRASPS = 72


@dataclass(frozen=True)
class Knock:
    """The experiment knocks ``object`` over after the ``after_places``-th successful put-down
    (or stack): it turns 90° about the horizontal axis at ``axis_deg`` and is pushed by
    ``shift_xy`` (m) — :func:`knock_over`. Had the robot already moved it, the untouched object
    nearest to it is knocked over instead."""

    object: str
    after_places: int
    axis_deg: float
    shift_xy: tuple

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class TaskScene:
    """One task: its family and seed, the scenario, the goal ("" = default), the bin's
    capacity, the true object poses (name → X_WO; ground truth), the knock-over, the grasps that
    slip once ((name, grasp index), ...), a description."""

    family: str
    seed: int
    scenario: object
    goal: str
    bin_capacity: int
    poses: dict
    knock: Knock | None = None
    slips: tuple = ()
    description: str = ""

    def __deepcopy__(self, memo):
        return self

    @property
    def names(self) -> list[str]:
        return [o.name for o in self.scenario.objects]

    def destinations(self):
        return default_destinations(self.bin_capacity)


# ------------------------------------------------------------------------------ what was learned
@functools.lru_cache(maxsize=None)
def learned_model(model: str, seed: int = 0) -> tuple:
    """(boxes in O, grasps) the robot learned of the built-in ``model`` at its birth: MVBB
    (fit-and-split, paper C defaults) on 600 points of its surface with 1 mm noise, and up to
    ``MAX_GRASPS`` valid box grasps, best first (O: the object's frame, standing as born)."""
    import trimesh

    from oac_drake.grasping.mvbb_pipeline import MvbbParams, plan_box_grasps
    from oac_drake.objects import get_object, object_mesh

    mesh = object_mesh(get_object(model))
    pts, _ = trimesh.sample.sample_surface(mesh, 600, seed=seed)
    pts = np.asarray(pts, float) + np.random.default_rng(seed).normal(0, 0.001, (len(pts), 3))
    tree, H, _ = plan_box_grasps(pts, MvbbParams(table_z=None, seed=seed))
    boxes = tuple(Box(np.asarray(tree.centers[i], float), np.asarray(tree.rotations[i], float),
                      np.asarray(tree.extents[i], float) / 2) for i in tree.leaves)
    ok = np.flatnonzero(H.valid)[:MAX_GRASPS]
    grasps = tuple(GraspBelief(k, np.asarray(H.X_WG[i], float), float(H.opening[i]), "box")
                   for k, i in enumerate(ok))
    return boxes, grasps


@functools.lru_cache(maxsize=None)
def true_shape(model: str) -> tuple:
    """(the true box in O: the mesh's bounds, 1500 surface points in O) of ``model``."""
    import trimesh

    from oac_drake.objects import get_object, object_mesh

    mesh = object_mesh(get_object(model))
    lo, hi = np.asarray(mesh.bounds[0], float), np.asarray(mesh.bounds[1], float)
    pts, _ = trimesh.sample.sample_surface(mesh, 1500, seed=1)
    return Box((lo + hi) / 2, np.eye(3), (hi - lo) / 2), np.asarray(pts, float)


# ------------------------------------------------------------------------------ the truth
@dataclass
class TrueWorld:
    """The simulated truth of a scene (evaluation only): model per object, pose per object,
    the object in the hand."""

    models: dict
    poses: dict
    destinations: tuple
    holding: str = ""

    def body(self, name: str) -> ObjectBelief:
        """The object as it truly is (its true box at its true pose)."""
        return ObjectBelief(name, self.poses[name], (true_shape(self.models[name])[0],))

    def points_W(self, name: str) -> np.ndarray:
        P = true_shape(self.models[name])[1]
        X = self.poses[name]
        return P @ X[:3, :3].T + X[:3, 3]

    def state(self) -> TaskState:
        return TaskState(tuple(self.body(n) for n in self.poses), self.destinations,
                         holding=self.holding)


def pose(xy, yaw_deg: float = 0.0, z: float = 0.0) -> np.ndarray:
    a = np.deg2rad(yaw_deg)
    X = np.eye(4)
    X[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    X[:3, 3] = [xy[0], xy[1], z]
    return X


def knock_over(X_WO: np.ndarray, model: str, knock: "Knock") -> np.ndarray:
    """The pose after ``knock`` (lying on its side, pushed; its base point moves by
    ``shift_xy``)."""
    c0 = bottom_face(ObjectBelief("x", X_WO, (true_shape(model)[0],))).center[:2]
    Y = lying(X_WO, model, knock.axis_deg)
    c1 = bottom_face(ObjectBelief("x", Y, (true_shape(model)[0],))).center[:2]
    Y[:2, 3] += c0 - c1 + np.asarray(knock.shift_xy, float)
    return Y


def lying(X_WO: np.ndarray, model: str, axis_deg: float) -> np.ndarray:
    """X_WO fallen on its side: turned 90° about its own x axis (``axis_deg`` < 90) or y axis
    (else), then by ``axis_deg`` about the vertical, resting on the table (its lowest true
    point at z = 0) — on a face, as a knocked-over box or can comes to rest."""
    a = float(axis_deg)
    k = np.array([1.0, 0.0, 0.0]) if a % 180.0 < 90.0 else np.array([0.0, 1.0, 0.0])
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R_tip = np.eye(3) + K + K @ K                  # Rodrigues, 90° about the body axis
    t = np.deg2rad(a)
    Rz = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    X = np.array(X_WO, float)
    X[:3, :3] = Rz @ X[:3, :3] @ R_tip
    P = true_shape(model)[1] @ X[:3, :3].T
    X[2, 3] = -float(P[:, 2].min())
    return X


# ------------------------------------------------------------------------------ goal checks
def _in(world: TrueWorld, name: str, dest: str, p: GeometryParams,
        spot_fit: bool = False) -> bool:
    if name == world.holding:
        return False
    b = bottom_face(world.body(name), p)
    d = next(x for x in world.destinations if x.name == dest)
    ok = bool(b.flat and b.center[2] <= p.support_tol and d.contains(b.center))
    if ok and spot_fit:
        ok = bool(np.all(footprint(world.body(name)) <= np.sort(np.asarray(d.spot_size))))
    return ok


def _on(world: TrueWorld, a: str, b: str, p: GeometryParams) -> bool:
    if world.holding in (a, b):
        return False
    bf, tf = bottom_face(world.body(a), p), top_face(world.body(b), p)
    return bool(bf.flat and abs(bf.center[2] - tf.center[2]) <= p.support_tol
                and tf.contains_xy(bf.center, 0.01))


def goal_holds(scene: TaskScene, world: TrueWorld, spot_fit: bool = False
               ) -> tuple[bool, str]:
    """Whether the scene's goal holds in the true world (evaluation only), and what fails.
    The default goal: every object stands in the bin or the tray, and the bin holds
    min(capacity, number of objects) of them. ``spot_fit``: an object is in a destination
    only when its true footprint also fits the destination's spots (the tray's 7 × 7 cm
    compartments, the bin's 9.5 × 13 cm places) — the symbolic simulation has that in its
    physics (an object that does not fit rests tilted on the rim, so it is not flat there);
    the robot's station has the destinations as areas of the table top, so the robot mode
    scores with ``spot_fit=True``."""
    from oac_drake.cognition.pddl import parse_goal

    p = GeometryParams()
    if not scene.goal:
        names = scene.names
        stored = {n: _in(world, n, "bin", p, spot_fit) or _in(world, n, "tray", p, spot_fit)
                  for n in names}
        in_bin = sum(_in(world, n, "bin", p, spot_fit) for n in names)
        want = min(scene.bin_capacity, len(names))
        bad = [n for n, ok in stored.items() if not ok]
        ok = not bad and in_bin == want
        return ok, "ok" if ok else (f"not stored: {', '.join(bad)}" if bad else
                                    f"bin holds {in_bin}, expected {want}")
    atoms = parse_goal(scene.goal, world.state())
    bad = []
    for a in atoms:
        if a[0] == "in":
            ok = _in(world, a[1], a[2], p, spot_fit)
        elif a[0] == "on":
            ok = _on(world, a[1], a[2], p)
        elif a[0] == "stored":
            ok = _in(world, a[1], "bin", p, spot_fit) or _in(world, a[1], "tray", p, spot_fit)
        elif a[0] == "clear":
            ok = not any(_on(world, n, a[1], p) for n in world.poses if n != a[1])
        else:
            raise InputError(f"goal_holds: {a[0]} atoms are not checked on the truth")
        if not ok:
            bad.append("(" + " ".join(a) + ")")
    return not bad, "ok" if not bad else "fails: " + " ".join(bad)


# ------------------------------------------------------------------------------ the families
def _scenario(names_models, poses, family, seed):
    from oac_drake.scenario import ObjectEntry, Scenario, validate

    objs = []
    for (name, model) in names_models:
        X = poses[name]
        yaw = float(np.degrees(np.arctan2(X[1, 0], X[0, 0])))
        objs.append(ObjectEntry(name=name, model=model, position=[float(X[0, 3]),
                                                                  float(X[1, 3]), 0.0],
                                rpy_deg=[0.0, 0.0, round(yaw, 3)]))
    return validate(Scenario(objects=objs, seed=int(seed),
                             source=f"<task family {family}, seed {seed}>"))


def _radius(model: str) -> float:
    box, _ = true_shape(model)
    return float(np.linalg.norm(box.half[:2]))


def _scatter(rng, models, names, clearance=0.08, tries=4000) -> dict:
    """Poses apart (bounding circles ``clearance`` apart) in the start area, random yaws."""
    (x0, y0), (x1, y1) = START_AREA
    placed, out = [], {}
    for n, m in zip(names, models):
        r = _radius(m)
        for _ in range(tries):
            c = rng.uniform([x0, y0], [x1, y1])
            if all(np.linalg.norm(c - q) >= r + rq + clearance for q, rq in placed):
                break
        else:
            raise InputError(f"task scene: no free spot for {n}")
        placed.append((c, r))
        out[n] = pose(c, float(rng.uniform(0, 360)))
    return out


def _names(models) -> list[str]:
    seen, out = {}, []
    for m in models:
        seen[m] = seen.get(m, 0) + 1
        out.append(f"{m}_{seen[m]}")
    return out


def _shuffled(rng, items):
    order = rng.permutation(len(items))
    return [items[i] for i in order]


def capacity_scene(seed: int) -> TaskScene:
    rng = np.random.default_rng([int(seed), 0])
    k = int(rng.integers(1, 3))
    small = int(rng.integers(1, 4))
    models = list(rng.choice(LARGE, k, replace=False)) + list(rng.choice(SMALL, small))
    models = _shuffled(rng, [str(m) for m in models])
    names = _names(models)
    poses = _scatter(rng, models, names)
    return TaskScene("capacity", int(seed), _scenario(zip(names, models), poses, "capacity", seed),
                     "", k, poses, description=f"bin of capacity {k}; large: "
                     f"{', '.join(n for n, m in zip(names, models) if m in LARGE)}")


def stack_scene(seed: int) -> TaskScene:
    rng = np.random.default_rng([int(seed), 1])
    pick = sorted(rng.choice(len(LADDER), 3, replace=False))
    tower = [LADDER[i] for i in pick]                    # bottom, middle, top
    models = _shuffled(rng, list(tower))
    names = _names(models)
    by_model = dict(zip(models, names))
    poses = _scatter(rng, models, names, clearance=0.10)
    b, m, t = (by_model[x] for x in tower)
    goal = f"(and (on {t} {m}) (on {m} {b}))"
    return TaskScene("stack", int(seed), _scenario(zip(names, models), poses, "stack", seed),
                     goal, 6, poses, description=f"tower {t} on {m} on {b}")


def blocked_scene(seed: int, goal: str = "(in target bin)", family: str = "blocked"
                  ) -> TaskScene:
    rng = np.random.default_rng([int(seed), 2])
    (x0, y0), (x1, y1) = START_AREA
    c = rng.uniform([x0 + 0.1, y0 + 0.1], [x1 - 0.1, y1 - 0.1])
    yaw = float(rng.uniform(0, 90))
    R = pose((0, 0), yaw)[:2, :2]
    models = ["block"] + [str(m) for m in rng.choice(("block", "book"), 4)]
    names = ["target"] + _names(models[1:])
    poses = {"target": pose(c, yaw)}
    for (dx, dy), n, m in zip(((1, 0), (-1, 0), (0, 1), (0, -1)), names[1:], models[1:]):
        # a book turns its short side (5 cm) to the target, its length pointing away
        along = true_shape(m)[0].half[1 if m == "book" else 0]
        gap = float(rng.uniform(0.006, 0.012))
        xy = c + R @ (np.array([dx, dy], float) * (0.025 + gap + along))
        n_yaw = yaw + (90.0 if m == "book" and dx != 0 else 0.0)
        poses[n] = pose(xy, n_yaw)
    extra = int(rng.integers(0, 2))
    if extra:
        m = str(rng.choice(("can", "box")))
        for _ in range(2000):
            q = rng.uniform([x0, y0], [x1, y1])
            if all(np.linalg.norm(q - P[:2, 3]) > _radius(m) + 0.13 for P in poses.values()):
                poses[f"{m}_x"] = pose(q, float(rng.uniform(0, 360)))
                models.append(m)
                names.append(f"{m}_x")
                break
    order = _shuffled(rng, list(zip(names, models)))
    poses = {n: poses[n] for n, _ in order}
    return TaskScene(family, int(seed), _scenario(order, poses, family, seed), goal,
                     6, poses, description="a block in a ring of four neighbours"
                     + (f"; goal {goal}" if goal else ""))


def blocked_all_scene(seed: int) -> TaskScene:
    """:func:`blocked_scene` with the default goal (every object stored)."""
    return blocked_scene(seed, goal="", family="blocked_all")


def failure_scene(seed: int) -> TaskScene:
    rng = np.random.default_rng([int(seed), 3])
    n = int(rng.integers(3, 5))
    models = [str(m) for m in rng.choice(("block", "can", "book", "box"), n)]
    if not any(m in KNOCKABLE for m in models):
        models[0] = "block"
    names = _names(models)
    poses = _scatter(rng, models, names, clearance=0.10)
    cand = [x for x, m in zip(names, models) if m in KNOCKABLE]
    victim = str(rng.choice(cand))
    vm = models[names.index(victim)]
    knock = None
    (x0, y0), (x1, y1) = START_AREA
    for _ in range(500):
        ang = float(rng.uniform(0, 2 * np.pi))
        dist = float(rng.uniform(0.04, 0.07))
        k = Knock(victim, 1, float(rng.uniform(0, 180)), (dist * np.cos(ang), dist * np.sin(ang)))
        body = ObjectBelief(victim, knock_over(poses[victim], vm, k), (true_shape(vm)[0],))
        cb = bottom_face(body).center[:2]
        ok = all(np.linalg.norm(cb - poses[o][:2, 3]) > _radius(vm) + _radius(mo) + 0.01
                 for o, mo in zip(names, models) if o != victim)
        if ok and x0 <= cb[0] <= x1 and y0 <= cb[1] <= y1 and footprint(body)[1] <= 0.13:
            knock = k
            break
    if knock is None:
        raise InputError(f"failure scene {seed}: no place to knock {victim} over to")
    other = [x for x in names if x != victim]
    slip_obj = str(rng.choice(other))
    slips = ((slip_obj, 0),)
    return TaskScene("failure", int(seed), _scenario(zip(names, models), poses, "failure", seed),
                     "", 6, poses, knock, slips,
                     description=f"{victim} knocked over after the first put-down; "
                                 f"{slip_obj}'s grasp 0 slips once")


GENERATORS = {"capacity": capacity_scene, "stack": stack_scene, "blocked": blocked_scene,
              "failure": failure_scene, "blocked_all": blocked_all_scene}


def task_scene(family: str, seed: int) -> TaskScene:
    """The scene of ``family`` drawn from ``seed``."""
    if family not in GENERATORS:
        raise InputError(f"task family {family!r}: expected one of {', '.join(FAMILIES)}")
    return GENERATORS[family](int(seed))


def scene_world(scene: TaskScene) -> TrueWorld:
    models = {o.name: o.model for o in scene.scenario.objects}
    return TrueWorld(models, {n: np.array(X, float) for n, X in scene.poses.items()},
                     scene.destinations())


def belief_of(world: TrueWorld, rng, sigma_xy: float = 0.002, sigma_yaw_deg: float = 1.0,
              base_xy=(0.0, -0.45)) -> TaskState:
    """What the robot perceives of the true world: each object's pose with estimation noise
    (x, y: N(0, ``sigma_xy``), yaw about its base: N(0, ``sigma_yaw_deg``)) and its learned
    model (:func:`learned_model`), never the truth's geometry."""
    objs = []
    for n, X in world.poses.items():
        if n == world.holding:
            boxes, grasps = learned_model(world.models[n])
            objs.append(ObjectBelief(n, np.array(X, float), boxes, grasps))
            continue
        boxes, grasps = learned_model(world.models[n])
        c = bottom_face(world.body(n)).center
        a = np.deg2rad(rng.normal(0.0, sigma_yaw_deg))
        T = pose((0, 0))
        T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        T[:2, 3] = c[:2] - T[:2, :2] @ c[:2] + rng.normal(0.0, sigma_xy, 2)
        objs.append(ObjectBelief(n, T @ X, boxes, grasps))
    return TaskState(tuple(objs), world.destinations, base_xy=tuple(base_xy),
                     holding=world.holding)


def scene_belief(scene: TaskScene, rng) -> TaskState:
    return belief_of(scene_world(scene), rng)
