"""Generate the OBJ meshes of the built-in objects and the PG 70 SDF (run from the repo root:
``python models/generate_models.py``). Outputs are committed; this script documents how they were
made and regenerates them deterministically."""

from pathlib import Path

import numpy as np
import trimesh

from oac_drake.geometry.convex_decomposition import tube_arc

OUT = Path(__file__).resolve().parent / "objects"


def revolve(profile, sections=64):
    """Surface of revolution about z of a (r, z) polyline."""
    return trimesh.creation.revolve(np.asarray(profile, float), sections=sections)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    # Mug: open cylinder shell (outer r 40 mm, wall 4 mm, height 90 mm, 6 mm bottom).
    ro, ri, h, b = 0.040, 0.036, 0.090, 0.006
    mug = revolve([[0, 0], [ro, 0], [ro, h], [ri, h], [ri, b], [0, b]])
    mug.export(OUT / "mug_body.obj", include_normals=True)
    # Handle: a closed tube (radius 6 mm) on an arc of radius 22 mm centred 6 mm outside the
    # wall, its capped ends inside the wall (x = 39 mm), so it is a closed solid of its own
    # (volume, convex decomposition) and looks joined to the body.
    a = np.arccos((ro - 0.001 - (ro + 0.006)) / 0.022)
    handle = tube_arc(0.022, 0.006, -a, a, n_arc=32, n_ring=16)
    handle.apply_translation([ro + 0.006, 0, h / 2])
    handle.export(OUT / "mug_handle.obj", include_normals=True)
    # Bottle shoulder: from the 30 mm body radius at z=0.14 to the 13 mm neck at z=0.165.
    shoulder = revolve([[0, 0.14], [0.03, 0.14], [0.013, 0.165], [0, 0.165]])
    shoulder.export(OUT / "bottle_shoulder.obj", include_normals=True)
    # Bowl: a shell of a spherical cap, rim radius 70 mm, height 50 mm, wall 4 mm, flat foot.
    t = np.linspace(0, 1, 24)
    R, H, w = 0.070, 0.050, 0.004
    outer = np.c_[0.03 + (R - 0.03) * np.sin(t * np.pi / 2), H * (1 - np.cos(t * np.pi / 2))]
    inner = np.c_[(0.03 + (R - 0.03) * np.sin(t * np.pi / 2)) - w, w + (H - w) * (1 - np.cos(t * np.pi / 2))]
    prof = np.vstack([[0, 0], outer, inner[::-1], [0, w]])
    revolve(prof).export(OUT / "bowl.obj", include_normals=True)
    # Cone: base radius 45 mm, height 110 mm.
    revolve([[0, 0], [0.045, 0], [0.0, 0.11]]).export(OUT / "cone.obj", include_normals=True)
    from oac_drake import arm, gripper, station_models
    gripper.write_sdf()
    arm.write_sdf()
    station_models.write_sdfs()
    print("wrote", sorted(p.name for p in OUT.glob("*.obj")))


if __name__ == "__main__":
    main()
