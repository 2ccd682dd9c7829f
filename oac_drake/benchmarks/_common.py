"""What every benchmark shares: seeds, the sweep options, provenance and the results files.

* **Seeds.** :data:`EVALUATION_SEED` (1000) is the default of every benchmark's ``--seed``: no
  setting of oac-drake was tuned on it. :data:`DEVELOPMENT_SEED` (0) is what the development
  used (docs/benchmarks.md says which setting was chosen on which runs); pass ``--seed 0`` to
  reproduce those runs.
* **Sweep options.** ``--workers N`` / ``--address ADDR`` (:mod:`oac_drake.sweep`).
* **Provenance.** :class:`Run` records the git commit (and whether the work tree had uncommitted
  changes), the date, the machine (cores, CPU model from /proc/cpuinfo, load average at the
  start and the end), the versions, the command line, the seeds, how the sweep ran (engine,
  worker count) and the SHA-256 of every source the benchmark depends on when the run starts
  (``sources``: its modules by the import graph, the models and scenarios they locate;
  :mod:`oac_drake.benchmarks._sources`), which ``oac-drake bench --check`` compares with the
  sources now. :meth:`Run.finish` puts it under ``"provenance"`` in the report.
* **Results files.** ``--out DIR`` (default ``out/bench``) always receives the report as
  ``DIR/NAME.json``; ``--json FILE`` writes it anywhere else too (``-``: standard output);
  ``--publish`` writes it to
  ``benchmarks/results/NAME.json`` in the repository (the committed figures that the tables in
  docs/ are generated from, :mod:`oac_drake.benchmarks._tables`).
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

from oac_drake.errors import InputError
from oac_drake.jsonio import write_json

__all__ = ["EVALUATION_SEED", "DEVELOPMENT_SEED", "add_bench_arguments", "Run", "repo_root",
           "results_dir", "machine_info", "git_info", "paper_label"]

#: default --seed of every benchmark: never used while tuning anything
EVALUATION_SEED = 1000
#: the seed the development (tuning) runs used
DEVELOPMENT_SEED = 0


def paper_label(same_quantity: bool) -> str:
    """Column title for a paper's figure: ``paper`` only when the quantity and the data are the
    paper's; ``paper (other data)`` when the quantity is the same but measured on other
    objects/scenes/images."""
    return "paper" if same_quantity else "paper (other data)"


def add_bench_arguments(ap, *, seed_default: int = EVALUATION_SEED, quick: bool = True,
                        sweep: bool = True) -> None:
    """``--seed``, ``--out``, ``--json``, ``--publish``, ``--quiet`` (+ ``--quick``) and the sweep
    options. ``--help`` shows no reST markup of the module docstrings."""
    from oac_drake.commands._common import plain_help

    plain_help(ap)
    g = ap.add_argument_group("benchmark options (every oac-drake benchmark)")
    if not any("--out" in a.option_strings for a in ap._actions):
        g.add_argument("--out", metavar="DIR", default=str(Path("out") / "bench"),
                       help="output directory: the report is written to DIR/NAME.json "
                            "(default: out/bench)")
    g.add_argument("--seed", type=int, default=seed_default,
                   help=f"base seed; default {seed_default} is an evaluation seed no tuning used "
                        f"(the development runs used {DEVELOPMENT_SEED})")
    g.add_argument("--json", default=None, metavar="FILE",
                   help="write the report (with provenance) as strict JSON to FILE")
    g.add_argument("--publish", action="store_true",
                   help="write the report to benchmarks/results/NAME.json in the repository "
                        "(the committed figures docs/ tables are generated from)")
    g.add_argument("--quiet", action="store_true", help="no progress bars")
    if quick and not any("--quick" in a.option_strings for a in ap._actions):
        g.add_argument("--quick", action="store_true", help="a short development run")
    if sweep:
        from oac_drake.sweep import add_sweep_arguments

        add_sweep_arguments(ap)


def repo_root() -> Path | None:
    """The oac-drake checkout this package runs from (a folder with pyproject.toml and .git),
    or None when it is installed elsewhere."""
    here = Path(__file__).resolve()
    for p in here.parents:
        if (p / "pyproject.toml").is_file() and (p / ".git").exists():
            return p
    return None


def results_dir() -> Path:
    """``benchmarks/results`` of the checkout (InputError when not running from one)."""
    root = repo_root()
    if root is None:
        raise InputError("--publish: oac-drake is not running from a git checkout, so there is "
                         "no benchmarks/results/ to publish to; use --json FILE")
    return root / "benchmarks" / "results"


def _git(*cmd: str, strip: bool = True) -> str | None:
    root = repo_root()
    if root is None:
        return None
    try:
        r = subprocess.run(["git", *cmd], cwd=root, capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if r.returncode != 0:
        return None
    return r.stdout.strip() if strip else r.stdout


#: paths whose uncommitted changes do not make a run "dirty" (they cannot change a result)
NOT_CODE = ("benchmarks/results/", "docs/", "README.md")


def changes_code(porcelain: str) -> bool:
    """True if ``git status --porcelain`` output lists a changed path outside
    :data:`NOT_CODE` (each line is ``XY PATH`` or ``XY OLD -> NEW``)."""
    for line in porcelain.splitlines():
        if len(line) < 4:
            continue
        for path in line[3:].split(" -> "):
            if not path.strip('"').startswith(NOT_CODE):
                return True
    return False


def git_info() -> dict:
    """Commit, branch and whether tracked files other than :data:`NOT_CODE` (results, docs)
    had uncommitted changes."""
    commit = _git("rev-parse", "HEAD")
    # porcelain lines are "XY PATH": keep the leading blank of the first one (no strip)
    status = _git("status", "--porcelain", "--untracked-files=no", strip=False)
    dirty = None if status is None else changes_code(status)
    return {"commit": commit, "branch": _git("rev-parse", "--abbrev-ref", "HEAD"),
            "dirty": dirty}


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def _load() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def machine_info() -> dict:
    """Cores, CPU model, memory and the load average (1, 5, 15 min) now."""
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem = round(int(line.split()[1]) / 1024 ** 2, 1)
    except (OSError, ValueError, IndexError):
        pass
    return {"cores": os.cpu_count(), "cpu_model": _cpu_model(), "memory_gb": mem,
            "platform": platform.platform(), "hostname": platform.node(),
            "load_average_start": _load()}


def _versions() -> dict:
    out = {"python": platform.python_version()}
    from oac_drake import __version__

    out["oac_drake"] = __version__
    for mod in ("numpy", "pydrake", "distributed"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", None)
        except ImportError:
            out[mod] = None
    if out.get("pydrake") is None:
        try:
            from importlib.metadata import version

            out["pydrake"] = version("drake")
        except Exception:  # noqa: BLE001
            pass
    return out


class Run:
    """One benchmark run: call at the start (records date and load), :meth:`finish` at the end.

    Args:
        name: the benchmark's name (``reflex``): results go to ``benchmarks/results/NAME.json``.
        argv: the benchmark's arguments (as given after ``oac-drake bench NAME``).
        args: the parsed arguments (for ``--json``, ``--publish``, ``--seed``, ``--workers``).
    """

    def __init__(self, name: str, argv: list[str], args):
        self.name, self.argv, self.args = name, list(argv), args
        if getattr(args, "publish", False) and getattr(args, "quick", False):
            raise InputError("--publish: a --quick run is a development run; publish full runs "
                             "only")
        self.started = _dt.datetime.now(_dt.timezone.utc)
        self.t0 = time.perf_counter()
        self.machine = machine_info()
        self.git = git_info()                   # the code as it was when the run started
        self.sources = _sources_of(name)        # and the hash of every source it depends on
        self.sweeps: list[dict] = []

    def record_sweep(self, label: str | None = None) -> None:
        """Remember how the last :func:`oac_drake.sweep.run_tasks` call ran."""
        from oac_drake.sweep import last_sweep_info

        info = last_sweep_info()
        if info is not None:
            self.sweeps.append({"label": label, **info.as_dict()})

    def provenance(self, seeds) -> dict:
        m = dict(self.machine)
        m["load_average_end"] = _load()
        return {
            "benchmark": self.name,
            "command": "oac-drake bench " + " ".join([self.name] + [shlex.quote(a)
                                                                   for a in self.argv]),
            "argv": sys.argv,
            "git": self.git,
            "date_start": self.started.isoformat(timespec="seconds"),
            "date_end": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "wall_seconds": round(time.perf_counter() - self.t0, 1),
            "machine": m,
            "versions": _versions(),
            "seeds": list(seeds) if seeds is not None else None,
            "base_seed": getattr(self.args, "seed", None),
            "evaluation_seed": getattr(self.args, "seed", None) != DEVELOPMENT_SEED,
            "workers": getattr(self.args, "workers", 1),
            "address": getattr(self.args, "address", None),
            "sweeps": self.sweeps,
            "quick": bool(getattr(self.args, "quick", False)),
            "sources_digest": None if self.sources is None else sources_digest(self.sources),
            "sources": self.sources,
        }

    def finish(self, report: dict, seeds=None) -> dict:
        """Add ``provenance`` to ``report`` and write ``--json`` / ``--publish``; returns the
        report."""
        report = dict(report)
        report["benchmark"] = self.name
        report["provenance"] = self.provenance(seeds)
        if getattr(self.args, "out", None):
            p = write_json(Path(self.args.out) / f"{self.name}.json", report)
            print(f"report -> {p}")
        if getattr(self.args, "json", None):
            p = write_json(self.args.json, report)
            if str(p) != "-":
                print(f"json -> {p}")
        if getattr(self.args, "publish", False):
            p = write_json(results_dir() / f"{self.name}.json", report)
            print(f"published -> {p}")
        return report


def _sources_of(name: str) -> dict | None:
    """:func:`oac_drake.benchmarks._sources.benchmark_sources` of benchmark ``name`` (None for
    a name that is no benchmark module, e.g. a test's)."""
    from oac_drake.benchmarks._sources import benchmark_sources, module_index

    if f"oac_drake.benchmarks.{name}" not in module_index():
        return None
    return benchmark_sources(name)


def sources_digest(sources: dict) -> str:
    from oac_drake.benchmarks._sources import sources_digest as digest

    return digest(sources)


def jittered_scenario(scenario: str, rng, jitter: float, random_yaw: bool = True,
                      yaw_jitter_deg: float | None = None, first_seed: int | None = None) -> str:
    """YAML text of ``scenario`` (a built-in name or a file) with every placed object's x, y
    moved by U(±jitter) and its yaw drawn from U(0°, 360°) (``random_yaw``) or moved by
    U(±yaw_jitter_deg); the scenario's own seed is ``first_seed`` or else drawn from ``rng``
    first. Evaluation scenes of the benchmarks: the same ``rng`` state gives the same scene."""
    import numpy as np
    import yaml

    from oac_drake.resources import scenario_path

    p = Path(scenario)
    path = p if p.suffix else scenario_path(scenario)
    if not path.is_file():
        raise InputError(f"scenario '{scenario}': no such built-in scenario or file")
    data = yaml.safe_load(path.read_text()) or {}
    scenario_seed = int(rng.integers(0, 2 ** 31 - 1)) if first_seed is None else int(first_seed)
    for o in data.get("objects", []):
        if o.get("position") is not None:
            q = np.asarray(o["position"], float)
            q[:2] += rng.uniform(-jitter, jitter, 2)
            o["position"] = [round(float(v), 4) for v in q]
        if random_yaw:
            o["rpy_deg"] = [0, 0, round(float(rng.uniform(0, 360)), 1)]
        elif yaw_jitter_deg:
            r = list(o.get("rpy_deg") or [0, 0, 0])
            r[2] = round(float(r[2]) + float(rng.uniform(-yaw_jitter_deg, yaw_jitter_deg)), 1)
            o["rpy_deg"] = r
    data["seed"] = scenario_seed
    return yaml.safe_dump(data)
