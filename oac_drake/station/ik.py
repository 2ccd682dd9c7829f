"""Robot-only inverse kinematics and collision queries (arm + PG 70 + table, no objects).

:class:`RobotIk` is what a controller of the station may use to plan: it knows the robot and the
table (the static world), never the objects, so planning with it reads no ground truth.
:func:`add_robot` and :func:`filter_arm_collisions` are shared by the station and the IK plant so
both see the same geometry and the same collision filters.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder

from oac_drake import arm as arm_model
from oac_drake import gripper as pg70
from oac_drake.errors import IkError
from oac_drake.station.models import ARM_BASE_XY, TABLE_SDF_PATH

# The arm base is turned so that j1 = 0 faces the table (+y of W).
X_W_ARMBASE = RigidTransform(RollPitchYaw(0, 0, np.pi / 2), [ARM_BASE_XY[0], ARM_BASE_XY[1], 0.0])


def add_robot(plant: MultibodyPlant, parser: Parser):
    """Add the table (static), the arm welded at X_W_ARMBASE and the PG 70 welded to the
    flange; returns the (arm, gripper) model instances."""
    parser.AddModels(str(TABLE_SDF_PATH))  # static model: welded to W
    (arm,) = parser.AddModels(str(arm_model.ARM_SDF_PATH))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_W_ARMBASE)
    (grip,) = parser.AddModels(str(pg70.PG70_SDF_PATH))
    plant.WeldFrames(plant.GetFrameByName("flange", arm), plant.GetFrameByName("pg70_body", grip))
    return arm, grip


def filter_arm_collisions(plant: MultibodyPlant, scene_graph: SceneGraph, arm_instance,
                          gripper_instance) -> None:
    """Exclude collisions within the proximal (base..link3) and within the distal (link3..gripper)
    groups of the arm: neighbouring links overlap at the joints by construction. Pairs across the
    groups (wrist or gripper against base and shoulder) stay, so self-collision is still seen."""
    def geoms(bodies):
        ids = []
        for b in bodies:
            ids += plant.GetCollisionGeometriesForBody(b)
        return GeometrySet(ids)

    a = lambda n: plant.GetBodyByName(n, arm_instance)
    g = [plant.GetBodyByName(n, gripper_instance) for n in ("pg70_body", "left_jaw", "right_jaw")]
    proximal = [a("base"), a("link1"), a("link2"), a("link3")]
    distal = [a("link3"), a("link4"), a("link5"), a("link6")] + g
    mgr = scene_graph.collision_filter_manager()
    mgr.Apply(CollisionFilterDeclaration().ExcludeWithin(geoms(proximal)))
    mgr.Apply(CollisionFilterDeclaration().ExcludeWithin(geoms(distal)))


class RobotIk:
    """Inverse kinematics of the grasp frame G on a robot-only plant, with collision checks
    against the table, the floor and the robot itself.

    Every answer is a pure function of its arguments: the random restarts of :meth:`solve` are
    drawn from a generator seeded by ``seed`` and the call's own inputs (pose, seed joints,
    jaw opening), and the plant's context is only scratch space set before each use. So two
    systems asking the same question get the same answer whatever else was asked before, in
    any order (no hidden state shared through the IK); still, each system of the OAC diagram
    owns its own instance, as a controller owns its own solver.

    Args:
        seed: seed of the random restarts.
    """

    def __init__(self, seed: int = 1):
        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        arm, grip = add_robot(plant, Parser(plant))
        plant.Finalize()
        self.plant, self.sg, self.arm, self.grip = plant, sg, arm, grip
        filter_arm_collisions(plant, sg, arm, grip)   # the same filters as the station
        self.diagram = builder.Build()
        self.ctx = self.diagram.CreateDefaultContext()
        self.pctx = plant.GetMyMutableContextFromRoot(self.ctx)
        self.sgctx = sg.GetMyContextFromRoot(self.ctx)
        self.G = plant.GetFrameByName("grasp_frame", grip)
        self.lower = np.deg2rad(arm_model.JOINT_LIMITS_DEG[:, 0])
        self.upper = np.deg2rad(arm_model.JOINT_LIMITS_DEG[:, 1])
        self.seed = int(seed)
        self._arm_idx = [plant.GetJointByName(n, arm).position_start()
                         for n in arm_model.JOINT_NAMES]
        self._jaw_idx = [plant.GetJointByName(n, grip).position_start()
                         for n in ("left_jaw_joint", "right_jaw_joint")]

    def _set(self, q_arm, jaw_opening):
        self.plant.SetPositions(self.pctx, self.arm, np.asarray(q_arm, float))
        self.plant.SetPositions(self.pctx, self.grip, [jaw_opening / 2] * 2)

    def fk(self, q_arm, jaw_opening: float = 0.0) -> RigidTransform:
        """X_WG at arm joints ``q_arm``."""
        self._set(q_arm, jaw_opening)
        return self.plant.CalcRelativeTransform(self.pctx, self.plant.world_frame(), self.G)

    def collisions(self, q_arm, jaw_opening: float, margin: float = 0.0) -> list[tuple[str, str]]:
        """Pairs of bodies in collision (penetration, or closer than ``margin``) at ``q_arm``;
        objects are not part of this plant."""
        self._set(q_arm, jaw_opening)
        qo = self.sg.get_query_output_port().Eval(self.sgctx)
        insp = qo.inspector()
        out = []
        for pair in qo.ComputeSignedDistancePairwiseClosestPoints(max_distance=margin + 1e-6):
            if pair.distance < margin:
                a = self.plant.GetBodyFromFrameId(insp.GetFrameId(pair.id_A)).name()
                b = self.plant.GetBodyFromFrameId(insp.GetFrameId(pair.id_B)).name()
                out.append((a, b))
        return out

    def solve(self, X_WG, q_seed, q_home=None, *, position_tol: float = 5e-4,
              angle_tol_deg: float = 0.5, check_collision: bool = True,
              jaw_opening: float = pg70.MAX_OPENING, restarts: int = 6) -> np.ndarray:
        """Arm joint angles (6,) that put G at ``X_WG`` (4×4 or RigidTransform), close to
        ``q_seed``; tries ``q_seed``, ``q_home`` and random restarts. Raises :class:`IkError`
        naming the pose if no (collision-free) solution exists."""
        X = X_WG if isinstance(X_WG, RigidTransform) else RigidTransform(np.asarray(X_WG, float))
        p = X.translation()
        if not np.all(np.isfinite(X.GetAsMatrix4())):
            raise IkError(f"solve_ik: target pose is not finite: {X.GetAsMatrix4()}")
        # quick reach test: wrist centre farther than the arm can stretch
        shoulder = X_W_ARMBASE.translation() + [0, 0, arm_model.SHOULDER_HEIGHT]
        flange = p - X.rotation().matrix()[:, 2] * pg70.FLANGE_TO_GRASP
        wrist = flange - X.rotation().matrix()[:, 2] * arm_model.WRIST_TO_FLANGE
        if np.linalg.norm(wrist - shoulder) > arm_model.UPPER_ARM + arm_model.FOREARM + 1e-3:
            raise IkError(f"solve_ik: gripper pose at p_WG = {np.round(p, 3).tolist()} is out of "
                          f"reach (wrist centre {np.linalg.norm(wrist - shoulder):.3f} m from the "
                          f"shoulder; the arm reaches {arm_model.UPPER_ARM + arm_model.FOREARM:.2f} m)")
        q_seed = np.asarray(q_seed, float)
        seeds = [q_seed] + ([] if q_home is None else [np.asarray(q_home, float)])
        n_fixed = len(seeds)
        rng = self._restart_rng(X.GetAsMatrix4(), q_seed, jaw_opening)
        seeds += [rng.uniform(self.lower * 0.8, self.upper * 0.8) for _ in range(restarts)]
        best, best_cost, reason = None, np.inf, "no solver result"
        for k, seed in enumerate(seeds):
            q, ok = self._solve_once(X, seed, q_seed, position_tol, angle_tol_deg, jaw_opening,
                                     min_distance=(0.003 if k >= n_fixed and check_collision
                                                   else None))
            if not ok:
                reason = "the solver found no joint angles meeting the pose"
                continue
            if check_collision:
                col = self.collisions(q, jaw_opening)
                if col:
                    reason = f"every solution collides ({col[0][0]} with {col[0][1]})"
                    continue
            cost = float(np.sum((q - q_seed) ** 2))
            if cost < best_cost:
                best, best_cost = q, cost
            if k == 0 or cost < 0.5:
                break
        if best is None:
            raise IkError(f"solve_ik: no collision-free solution for p_WG = "
                          f"{np.round(p, 3).tolist()}, rpy = "
                          f"{np.round(np.rad2deg(RollPitchYaw(X.rotation()).vector()), 1).tolist()} deg: "
                          f"{reason}")
        return best

    def _restart_rng(self, X: np.ndarray, q_seed: np.ndarray, jaw_opening: float):
        """The random restarts' generator: seeded by ``seed`` and the question (rounded to
        1e-9, so a bit of float noise in the pose does not draw other restarts)."""
        import hashlib

        key = np.round(np.concatenate([np.asarray(X, float).ravel(), q_seed.ravel(),
                                       [float(jaw_opening)]]), 9) + 0.0
        h = hashlib.blake2b(key.tobytes(), digest_size=8).digest()
        return np.random.default_rng([self.seed, int.from_bytes(h, "little")])

    def _solve_once(self, X, seed, q_nominal, position_tol, angle_tol_deg, jaw_opening,
                    min_distance=None):
        plant = self.plant
        self._set(seed, jaw_opening)
        ik = InverseKinematics(plant, self.pctx, with_joint_limits=True)
        p = X.translation()
        tol = np.full(3, position_tol)
        ik.AddPositionConstraint(self.G, np.zeros(3), plant.world_frame(), p - tol, p + tol)
        ik.AddOrientationConstraint(plant.world_frame(), X.rotation(), self.G, RotationMatrix(),
                                    np.deg2rad(angle_tol_deg))
        if min_distance is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance, 0.02)
        prog = ik.get_mutable_prog()
        qv = ik.q()
        for i in self._jaw_idx:
            prog.AddBoundingBoxConstraint(jaw_opening / 2, jaw_opening / 2, qv[i])
        q_full0 = plant.GetPositions(self.pctx).copy()
        prog.AddQuadraticErrorCost(np.eye(6) * 0.1, np.asarray(q_nominal, float), qv[self._arm_idx])
        prog.SetInitialGuess(qv, q_full0)
        result = Solve(prog)
        q = result.GetSolution(qv)[self._arm_idx]
        if not result.is_success():
            return q, False
        err = self.fk(q, jaw_opening)
        if np.linalg.norm(err.translation() - p) > max(2 * position_tol, 1e-3):
            return q, False
        return q, True
