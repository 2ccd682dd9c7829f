"""``OacConfig``: the configuration of every system of the OAC diagram, one object per system.

Each system keeps its own config dataclass next to its code (the grasp executor's
:class:`~oac_drake.systems.grasp_executor.ExecutorConfig`, the birth sequencer's
:class:`~oac_drake.systems.birth_sequencer.BirthConfig`, ...); :class:`OacConfig` gathers them,
with ``task`` choosing the task sequencer: ``"birth"`` (paper E: one object born), ``"explore"``
(birth after birth, each born object learned and put away) or ``"recognise"`` (recognise,
localise, plan and execute with a memory). :func:`load_oac_config` reads a YAML file whose keys
are these fields (nested mappings for the per-system configs), every field optional::

    task: explore
    explore: {max_attempts: 16, max_objects: 4}
    executor: {approach_speed: 0.08}
    proposal: {roi_hi: [0.25, 0.35, 0.30]}

An unknown key or a value of the wrong type is an :class:`~oac_drake.errors.InputError` naming
the file and the key.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace
from pathlib import Path

from oac_drake.accumulation.accumulator import AccumulationParams
from oac_drake.errors import InputError
from oac_drake.grasping.ega import ProposalParams, SuccessRules
from oac_drake.systems.birth_sequencer import BirthConfig
from oac_drake.systems.explore_sequencer import ExploreConfig
from oac_drake.systems.grasp_executor import ExecutorConfig
from oac_drake.systems.recognise_sequencer import RecogniseConfig
from oac_drake.systems.recogniser import RecogniserConfig

TASKS = ("birth", "explore", "recognise")


@dataclass(frozen=True)
class OacConfig:
    """Every system's config (module docstring). ``frame_period``: the frame grabber's (s);
    ``max_ik_checks``: the proposer's IK budget; ``model_min_observations``: a model feature
    must also be re-reconstructed by stereo this often (not in the paper); ``slip_tolerance``:
    the monitor's (m); ``ik_seed``: seed of every system's own IK restarts; ``pose_refine``:
    the pose estimator's refinement after paper A's estimate (``"planar"``: objects standing
    as they stood when learned, a turn about the vertical; ``"6dof"``: objects on any stable
    face, docs/pose.md)."""

    task: str = "birth"
    explore: ExploreConfig = ExploreConfig()
    recognise: RecogniseConfig = RecogniseConfig()
    executor: ExecutorConfig = ExecutorConfig()
    birth: BirthConfig = BirthConfig()
    recogniser: RecogniserConfig = RecogniserConfig()
    proposal: ProposalParams = ProposalParams()
    rules: SuccessRules = SuccessRules()
    accumulation: AccumulationParams = AccumulationParams()
    frame_period: float = 0.05
    max_ik_checks: int = 100
    model_min_observations: int = 2
    slip_tolerance: float = 0.004
    ik_seed: int = 1
    pose_refine: str = "planar"
    #: connect the RGB-D cloud to the proposer (explore and birth): EGAs whose gripper would
    #: sweep through a seen surface are tried last, and pinches on solid edges add fitted wide
    #: grasps (grasping/ega.py seen_flags, fit_to_seen; not in the paper). False: the paper's
    #: reductions only (the ablation)
    seen_collision: bool = True

    def __post_init__(self):
        if self.task not in TASKS:
            raise InputError(f"OacConfig.task: expected one of {', '.join(TASKS)}, got "
                             f"{self.task!r}")
        if self.explore.task != ("explore" if self.task == "explore" else "birth"):
            object.__setattr__(self, "explore", replace(
                self.explore, task="explore" if self.task == "explore" else "birth"))

    def with_(self, **changes) -> "OacConfig":
        """A copy with fields changed; ``name__field=value`` changes a per-system field, e.g.
        ``cfg.with_(explore__max_attempts=3)``."""
        top = {k: v for k, v in changes.items() if "__" not in k}
        out = replace(self, **top)
        for k, v in changes.items():
            if "__" in k:
                part, name = k.split("__", 1)
                out = replace(out, **{part: replace(getattr(out, part), **{name: v})})
        return out


def _build(cls, data, where: str):
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kw = {}
    for key, value in data.items():
        if key not in fields:
            raise InputError(f"{where}: unknown key {key!r} (expected one of "
                             f"{', '.join(sorted(fields))})")
        f = fields[key]
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        if value is None and "None" in str(f.type):
            kw[key] = None            # an optional setting switched off (e.g. lift: null)
        elif dataclasses.is_dataclass(default):
            kw[key] = _build(type(default), value, f"{where}.{key}")
        elif isinstance(default, tuple) and isinstance(value, list):
            kw[key] = tuple(tuple(v) if isinstance(v, list) else v for v in value)
        elif isinstance(default, bool) and not isinstance(value, bool):
            raise InputError(f"{where}.{key}: expected true/false, got {value!r}")
        elif isinstance(default, (int, float)) and not isinstance(default, bool) and not \
                isinstance(value, (int, float)):
            raise InputError(f"{where}.{key}: expected a number, got {value!r}")
        else:
            kw[key] = value
    try:
        return cls(**kw)
    except (TypeError, ValueError) as e:
        raise InputError(f"{where}: {e}") from None


def oac_config_from_dict(data: dict, where: str = "config") -> OacConfig:
    """An :class:`OacConfig` from plain data (e.g. parsed YAML); errors name ``where``."""
    return _build(OacConfig, data or {}, where)


def load_oac_config(path) -> OacConfig:
    """Read an :class:`OacConfig` from a YAML file (module docstring)."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"config file '{p}' does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise InputError(f"config file '{p}': not valid YAML ({e})") from None
    return oac_config_from_dict(data or {}, str(p))


__all__ = ["OacConfig", "load_oac_config", "oac_config_from_dict", "TASKS"]
