"""Generate the OBJ meshes of the built-in objects, the household scene's user-style mesh files
and the PG 70 SDF (run from the repo root: ``python oac_drake/models/generate_models.py``).
Outputs are committed; this script documents how they were made and regenerates them
deterministically.

``models/household/`` holds meshes in the formats users bring (``scenarios/household.yaml``):
an OBJ of quads and n-gons without normals, in two groups, with an .mtl colour (mug); a binary
STL in millimetres (bowl with a rim); a GLB of two parts with PBR colours, y up as glTF has it
(bottle and cap); a PLY with vertex colours, not closed (toy figure open underneath).
"""

from pathlib import Path

import numpy as np
import trimesh

from oac_drake.geometry.convex_decomposition import tube_arc

OUT = Path(__file__).resolve().parent / "objects"
HOUSEHOLD = Path(__file__).resolve().parent / "household"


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
    # Can: an opened tin, outer radius 25 mm, wall 2 mm, 100 mm high, 4 mm bottom, and a silver
    # rolled rim ring (3.5 mm high) around its top.
    rc, wc, hc, bc = 0.025, 0.002, 0.100, 0.004
    revolve([[0, 0], [rc, 0], [rc, hc], [rc - wc, hc], [rc - wc, bc], [0, bc]]).export(
        OUT / "can_body.obj", include_normals=True)
    revolve([[rc - 0.0002, hc - 0.0035], [rc + 0.0008, hc - 0.0035], [rc + 0.0008, hc + 0.0005],
             [rc - 0.0002, hc + 0.0005], [rc - 0.0002, hc - 0.0035]]).export(
        OUT / "can_rim.obj", include_normals=True)
    # Ball: a white cap above z = 42 mm on a pink ball (the cap's rim is a real edge to see,
    # high enough that a grasp spanning it closes near the equator, clear of the table).
    rb, zc = 0.025, 0.042
    a0 = np.arcsin((zc - rb) / rb)
    top = np.linspace(a0, np.pi / 2, 10)
    low = np.linspace(-np.pi / 2, a0, 28)
    revolve(np.c_[rb * np.cos(top), rb + rb * np.sin(top)], sections=48).export(
        OUT / "ball_top.obj", include_normals=True)
    revolve(np.c_[rb * np.cos(low), rb + rb * np.sin(low)], sections=48).export(
        OUT / "ball_bottom.obj", include_normals=True)
    # Cone: base radius 45 mm, height 110 mm.
    revolve([[0, 0], [0.045, 0], [0.0, 0.11]]).export(OUT / "cone.obj", include_normals=True)
    write_household()
    write_convex_pieces()
    from oac_drake import arm, gripper
    from oac_drake.station import models as station_models
    gripper.write_sdf()
    arm.write_sdf()
    station_models.write_sdfs()
    print("wrote", sorted(p.name for p in OUT.glob("*.obj")),
          sorted(p.name for p in HOUSEHOLD.iterdir()))


def quad_revolve_obj(profile, sections, caps=()):
    """OBJ lines (v, f) of a surface of revolution as quads: ``profile`` is a list of (r, z)
    rings (r > 0) joined by quad strips; ``caps`` lists ring indices closed by one n-gon."""
    prof = np.asarray(profile, float)
    a = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    lines = [f"v {r * np.cos(t):.6f} {r * np.sin(t):.6f} {z:.6f}" for r, z in prof for t in a]
    faces = []
    for i in range(len(prof) - 1):
        for j in range(sections):
            k = (j + 1) % sections
            faces.append([i * sections + j, i * sections + k, (i + 1) * sections + k,
                          (i + 1) * sections + j])
    for i in caps:
        ring = [i * sections + j for j in range(sections)]
        faces.append(ring[::-1] if i == 0 else ring)
    return lines, faces


def write_household():
    """The user-style meshes of ``scenarios/household.yaml`` (see the module docstring)."""
    HOUSEHOLD.mkdir(parents=True, exist_ok=True)
    # mug.obj: body of quads with n-gon bottoms (outer r 38 mm, wall 4 mm, 95 mm high, 7 mm
    # base), a triangulated handle as a second group; no normals; colour from mug.mtl.
    ro, ri, h, b = 0.038, 0.034, 0.095, 0.007
    v, f = quad_revolve_obj([[ro, 0], [ro, h], [ri, h], [ri, b]], 48, caps=(0, 3))
    handle = tube_arc(0.024, 0.0055, -np.arccos(-0.29), np.arccos(-0.29), n_arc=20, n_ring=12)
    handle.apply_translation([ro + 0.006, 0, h / 2])
    n0 = len(v)
    lines = ["# a mug as users export it: quads and n-gons, no normals, two groups",
             "mtllib mug.mtl", *v]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in handle.vertices]
    lines += ["g body", "usemtl glaze"] + ["f " + " ".join(str(i + 1) for i in q) for q in f]
    lines += ["g handle", "usemtl glaze"]
    lines += ["f " + " ".join(str(n0 + i + 1) for i in t) for t in handle.faces]
    (HOUSEHOLD / "mug.obj").write_text("\n".join(lines) + "\n")
    (HOUSEHOLD / "mug.mtl").write_text("newmtl glaze\nKd 0.85 0.20 0.25\n")
    # bowl.stl: binary STL in millimetres, a shell with a rolled rim: rim radius 60 mm, 45 mm
    # high, wall 3 mm, a 6 mm lip, flat foot of radius 30 mm.
    t = np.linspace(0, 1, 20)
    R, H, w = 60.0, 45.0, 3.0
    rr = 30 + (R - 30) * np.sin(t * np.pi / 2)
    zz = H * (1 - np.cos(t * np.pi / 2))
    outer = np.c_[rr, zz]
    inner = np.c_[rr - w, w + (H - w) * (1 - np.cos(t * np.pi / 2))]
    lip = [[R + 3.0, H - 2.0], [R + 3.0, H + 1.5], [R - w, H + 1.5]]
    prof = np.vstack([[0, 0], outer, lip, inner[::-1][1:], [0, w]])
    bowl = trimesh.creation.revolve(prof, sections=48)
    bowl.export(HOUSEHOLD / "bowl.stl")
    # bottle.glb: two parts (body with shoulder and neck; cap) with PBR base colours, y up.
    body = trimesh.creation.revolve(np.array([[0, 0], [0.031, 0], [0.031, 0.13], [0.014, 0.16],
                                              [0.013, 0.185], [0, 0.185]]), sections=48)
    cap = trimesh.creation.cylinder(radius=0.0155, height=0.02, sections=32)
    cap.apply_translation([0, 0, 0.194])
    zup_to_yup = trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0])
    scene = trimesh.Scene()
    for name, m, rgba in (("body", body, [40, 120, 200, 255]), ("cap", cap, [240, 240, 235, 255])):
        m.visual = trimesh.visual.TextureVisuals(
            material=trimesh.visual.material.PBRMaterial(name=name, baseColorFactor=rgba))
        scene.add_geometry(m, node_name=name, geom_name=name, transform=zup_to_yup)
    (HOUSEHOLD / "bottle.glb").write_bytes(scene.export(file_type="glb"))
    # toy.ply: a toy figure (body, head, arms, a base plate) with vertex colours, the body box
    # left open underneath (not closed: mass properties fall back to the convex pieces).
    body = trimesh.creation.box(extents=[0.036, 0.026, 0.05])
    body.apply_translation([0, 0, 0.031])
    body.update_faces(body.face_normals[:, 2] > -0.5)       # no bottom
    head = trimesh.creation.icosphere(subdivisions=2, radius=0.015)
    head.apply_translation([0, 0, 0.069])
    arms = [trimesh.creation.box(extents=[0.01, 0.01, 0.035]) for _ in range(2)]
    arms[0].apply_translation([0.023, 0, 0.036])
    arms[1].apply_translation([-0.023, 0, 0.036])
    base = trimesh.creation.box(extents=[0.044, 0.034, 0.006])
    base.apply_translation([0, 0, 0.003])
    parts = [(body, [250, 200, 30]), (head, [250, 170, 140]), (arms[0], [250, 200, 30]),
             (arms[1], [250, 200, 30]), (base, [60, 60, 70])]
    for m, c in parts:
        m.visual.vertex_colors = np.tile(c + [255], (len(m.vertices), 1))
    toy = trimesh.util.concatenate([m for m, _ in parts])
    toy.export(HOUSEHOLD / "toy.ply")



def write_convex_pieces():
    """Decompose the built-in objects' collision meshes (default parameters) into
    ``models/convex/<key>/`` so that no user runs CoACD for them (see convex_decomposition)."""
    import os
    import shutil
    import tempfile

    from oac_drake.geometry.convex_decomposition import shipped_dir

    dest = shipped_dir()
    shutil.rmtree(dest, ignore_errors=True)
    dest.mkdir(parents=True)
    old = os.environ.get("OAC_DRAKE_CACHE")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["OAC_DRAKE_CACHE"] = tmp
        try:
            from oac_drake.objects import BUILTIN_OBJECTS, part_decomposition

            for spec in BUILTIN_OBJECTS.values():
                for part in spec.parts:
                    if part.kind == "mesh" and part.collision:
                        d = part_decomposition(spec, part)
                        if not (dest / d.key).exists():
                            shutil.copytree(d.files[0].parent, dest / d.key)
        finally:
            if old is None:
                os.environ.pop("OAC_DRAKE_CACHE", None)
            else:
                os.environ["OAC_DRAKE_CACHE"] = old


if __name__ == "__main__":
    main()
