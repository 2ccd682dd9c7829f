"""Cognition: what the robot knows and decides, as pure Python (no Drake systems).

The object knowledge base (:mod:`.knowledge`), the recognition rules (:mod:`.recognition`), the
planner hand-off (:mod:`.pddl`) and the OAC records (:mod:`.records`). This layer sits below
``oac_drake.systems`` (which wraps it in LeafSystems) and above the algorithm cores
(perception, grasping, memory, pose, accumulation, geometry); it imports only the cores.
"""
