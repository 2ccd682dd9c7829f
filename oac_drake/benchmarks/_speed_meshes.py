"""The ``mvbb_meshes`` row of ``oac-drake bench speed``: the MVBB root box (paper C) against
trimesh ``oriented_bounds`` on a fixed set of ordinary meshes, timed the way a user meets it.

The ``mvbb`` row times clouds inside one long process after a warm-up; a user runs
``oac-drake mvbb FILE --gain 0`` once per file, so its ``seconds`` is the *first* call in a
fresh process (issue 23: on 2k-8k-vertex meshes that first call loaded numba and was 7x
trimesh's time). This row therefore measures, per mesh, in fresh processes
(``python -m oac_drake.benchmarks._speed_meshes FILE``):

* **first call** ("cold"): ours in one process -- the same call and timer as the CLI's
  ``seconds`` (:func:`~oac_drake.grasping.fit_split.fit_and_split` with t = 0, after the file is
  read) -- and trimesh's first ``oriented_bounds`` in another, each process having read the file
  the same way (its imports done, as in the CLI);
* **warm**: then, in the first process, ``repeats`` interleaved calls of both (medians);
* the two volumes (ours / trimesh's; every input point lies in both boxes).

Meshes (no downloads; 300-10 000 vertices): the built-in object meshes under
``oac_drake/models/objects`` and ``models/household`` that have >= 300 vertices, the full
visual meshes of the built-in everyday objects and of the procedural evaluation objects
(:mod:`oac_drake.object_sets`, seed 1000) that have >= 300, and trimesh primitives (icospheres,
a UV sphere, a torus, a capsule, a cylinder, an annulus, a subdivided box). They are written
once as OBJ files into ``build/speed/meshes`` and read back like any user file.

Goal: median time ratio <= 1 (first call and warm) and volume <= 1.00x trimesh's on every mesh.
The first-call times are one sample per mesh (one fresh process each): single meshes of a few
milliseconds scatter with the machine's load, the median over the 28 does not.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.benchmarks.speed import PRINTERS, SpeedContext, make_row, register_row

#: meshes of the row: name -> (vertices, faces) builder; see :func:`mesh_set`
MIN_VERTICES, MAX_VERTICES = 300, 10_000


def mesh_set(seed: int = 1000) -> dict:
    """name -> trimesh.Trimesh: the fixed ordinary meshes of the row (see the module
    docstring), each with MIN_VERTICES..MAX_VERTICES vertices, in metres."""
    import trimesh

    from oac_drake.geometry.mesh_import import import_mesh
    from oac_drake.object_sets import procedural_objects
    from oac_drake.objects import EVERYDAY_OBJECTS, get_object, object_mesh

    out = {}
    for f in builtin_mesh_files():
        out[f"{f.parent.name}/{f.name}"] = import_mesh(f, warn_units=False).trimesh(1.0)
    for name in EVERYDAY_OBJECTS:
        out[f"object/{name}"] = object_mesh(get_object(name))
    for spec in procedural_objects(seed, 12):
        out[f"procedural/{spec.name}"] = object_mesh(spec)
    c = trimesh.creation
    out.update({
        "trimesh/icosphere3": c.icosphere(3, radius=0.05),
        "trimesh/icosphere4": c.icosphere(4, radius=0.05),
        "trimesh/uv_sphere": c.uv_sphere(0.05, count=[64, 128]),
        "trimesh/torus": c.torus(0.05, 0.015, major_sections=128, minor_sections=48),
        "trimesh/capsule": c.capsule(0.1, 0.03, count=[48, 48]),
        "trimesh/cylinder": c.cylinder(0.03, 0.1, sections=256),
        "trimesh/annulus": c.annulus(0.02, 0.04, 0.05, sections=128),
        "trimesh/box_subdivided": c.box((0.1, 0.06, 0.04)).subdivide().subdivide()
        .subdivide().subdivide(),
    })
    return {k: m for k, m in out.items()
            if MIN_VERTICES <= len(m.vertices) <= MAX_VERTICES}


def builtin_mesh_files() -> list[Path]:
    """The shipped object meshes (``models/objects``, ``models/household``)."""
    from oac_drake.resources import model_path

    return [f for sub in ("objects", "household") for f in sorted(model_path(sub).iterdir())
            if f.suffix.lower() in (".obj", ".stl", ".ply", ".glb")]


def write_meshes(folder: Path, seed: int = 1000) -> dict[str, Path]:
    """The files of :func:`mesh_set`: the shipped ones as they are, the generated ones written
    as OBJ (full float64 digits) into ``folder`` (once; a cache)."""
    folder.mkdir(parents=True, exist_ok=True)
    shipped = {f"{f.parent.name}/{f.name}": f for f in builtin_mesh_files()}
    files = {}
    for name, m in mesh_set(seed).items():
        if name in shipped:
            files[name] = shipped[name]
            continue
        p = folder / (name.replace("/", "__") + ".obj")
        if not p.is_file():
            tmp = p.with_suffix(".tmp.obj")
            m.export(tmp, file_type="obj", include_normals=False, include_texture=False,
                     digits=17)
            tmp.replace(p)
        files[name] = p
    return files


def probe(path: str, first: str, repeats: int, seed: int) -> dict:
    """In this (fresh) process: read ``path`` as ``oac-drake mvbb`` does, time the first call of
    ``first`` ("ours" or "trimesh"), then ``repeats`` interleaved calls of both."""
    import trimesh

    from oac_drake.geometry.pointcloud_io import load_points
    from oac_drake.grasping.fit_split import fit_and_split

    pts = np.asarray(load_points(path, 1.0), float)

    def ours():
        t0 = time.perf_counter()         # the CLI's `seconds` (commands/mvbb.py::_decompose)
        tree = fit_and_split(pts, gain=0.0, min_points=5, grid=3, samples=200, seed=seed)
        return time.perf_counter() - t0, tree.root.volume

    def peer():
        t0 = time.perf_counter()
        _, ext = trimesh.bounds.oriented_bounds(pts)
        return time.perf_counter() - t0, float(np.prod(ext))

    fns = {"ours": ours, "trimesh": peer}
    cold, v = fns[first]()
    warm = {"ours": [], "trimesh": []}
    vols = {first: v}
    for _ in range(max(0, repeats)):
        for k in ("trimesh", "ours"):
            t, vols[k] = fns[k]()
            warm[k].append(t)
    return {"points": int(len(pts)), "first": first, "cold_seconds": cold, "warm": warm,
            "volume": vols.get("ours"), "trimesh_volume": vols.get("trimesh")}


def _run_probe(path: Path, first: str, repeats: int, seed: int) -> dict:
    cmd = [sys.executable, "-m", "oac_drake.benchmarks._speed_meshes", str(path), first,
           str(repeats), str(seed)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {r.stderr.strip()[-500:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def measure(files: dict[str, Path], repeats: int, seed: int) -> list[dict]:
    """Per mesh: the two fresh-process probes combined: ours first (then ``repeats`` warm
    pairs), trimesh first (its first call only)."""
    cases = []
    for name, path in files.items():
        a = _run_probe(path, "ours", repeats, seed)
        b = _run_probe(path, "trimesh", 0, seed)
        wo = statistics.median(a["warm"]["ours"])
        wp = statistics.median(a["warm"]["trimesh"])
        vr = a["volume"] / a["trimesh_volume"] if a["trimesh_volume"] > 0 else None
        cases.append({"input": name, "points": a["points"],
                      "cold_seconds": a["cold_seconds"],
                      "trimesh_cold_seconds": b["cold_seconds"],
                      "cold_ratio": a["cold_seconds"] / b["cold_seconds"],
                      "seconds": wo, "trimesh_seconds": wp, "time_ratio": wo / wp,
                      "volume": a["volume"], "trimesh_volume": a["trimesh_volume"],
                      "volume_ratio": vr})
    return cases


@register_row("mvbb_meshes")
def row_mvbb_meshes(ctx: SpeedContext) -> dict:
    files = write_meshes(ctx.cache_dir / "meshes")
    if ctx.quick:
        files = dict(list(files.items())[::3])
    cases = measure(files, max(1, ctx.repeats), ctx.seed)
    cold = [c["cold_ratio"] for c in cases]
    warm = [c["time_ratio"] for c in cases]
    vr = [c["volume_ratio"] for c in cases if c["volume_ratio"] is not None]
    ok = (statistics.median(cold) <= 1.0 and statistics.median(warm) <= 1.0
          and max(vr) <= 1.0 + 1e-6)
    return make_row(f"mvbb root, {len(cases)} ordinary meshes, first call (median)",
                    statistics.median(c["cold_seconds"] for c in cases),
                    "time ratio <= 1.0 (median, first call and warm), volume <= 1.00", ok,
                    peer="trimesh oriented_bounds (first call)",
                    peer_seconds=statistics.median(c["trimesh_cold_seconds"] for c in cases),
                    accuracy="max volume / trimesh", accuracy_value=max(vr),
                    details={"median_cold_ratio": statistics.median(cold),
                             "max_cold_ratio": max(cold),
                             "median_warm_ratio": statistics.median(warm),
                             "max_warm_ratio": max(warm),
                             "median_warm_seconds": statistics.median(c["seconds"]
                                                                      for c in cases),
                             "median_trimesh_warm_seconds": statistics.median(
                                 c["trimesh_seconds"] for c in cases),
                             "min_volume_ratio": min(vr), "cases": cases})


def print_cases(row: dict, file=None) -> None:
    """The per-mesh lines of a ``mvbb_meshes`` row."""
    d = row["details"]
    print(f"mvbb_meshes: first call ours/trimesh median {d['median_cold_ratio']:.3f} (max "
          f"{d['max_cold_ratio']:.2f}), warm median {d['median_warm_ratio']:.3f} (max "
          f"{d['max_warm_ratio']:.2f}); volume ratio {d['min_volume_ratio']:.5f} .. "
          f"{row['accuracy_value']:.5f}; per mesh:", file=file)
    for c in d["cases"]:
        print(f"  {c['input']:<34}{c['points']:>6} v  first {c['cold_seconds'] * 1e3:7.1f} / "
              f"{c['trimesh_cold_seconds'] * 1e3:7.1f} ms = {c['cold_ratio']:5.2f}x   warm "
              f"{c['seconds'] * 1e3:7.1f} / {c['trimesh_seconds'] * 1e3:7.1f} ms = "
              f"{c['time_ratio']:5.2f}x   volume {c['volume_ratio']:.5f}x", file=file)


PRINTERS["mvbb_meshes"] = print_cases


if __name__ == "__main__":  # the fresh-process probe (see :func:`probe`)
    a = sys.argv[1:]
    print(json.dumps(probe(a[0], a[1], int(a[2]), int(a[3]))))
