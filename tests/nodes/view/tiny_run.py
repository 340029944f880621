"""A tiny synthetic run dir for the viewer and report tests: every artifact kind the bridge makes, written
with the artifacts' own save() into outputs/<node>/, plus a run.json wiring them like graphs/bridge.yaml.
Built in well under a second (no fitting, no rendering), so the browser tests stay fast."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from splatbridge.artifacts import BRep, Cameras, Gaussians, Mesh, Metrics, Primitives, RenderSet, SurfaceSamples

PART_COLOURS = [[0.85, 0.3, 0.2], [0.2, 0.5, 0.85]]
OFFSET_MM = 0.5  # the "extracted" mesh is the GT pushed out by this much along its normals


def gt_mesh() -> Mesh:
    """A box (6 plane faces) beside a cylinder (side + 2 caps), mm, z up, with CAD face types."""
    import trimesh

    box = trimesh.creation.box((20, 20, 20))
    box.apply_translation((-15, 0, 10))
    cyl = trimesh.creation.cylinder(8, 24, sections=48)
    cyl.apply_translation((15, 0, 12))
    V = np.concatenate([box.vertices, cyl.vertices])
    F = np.concatenate([box.faces, cyl.faces + len(box.vertices)])
    part = np.r_[np.zeros(len(box.faces), np.int32), np.ones(len(cyl.faces), np.int32)]
    n = np.concatenate([box.face_normals, cyl.face_normals])
    cad = np.empty(len(F), np.int32)
    box_side = np.argmax(np.abs(box.face_normals), 1) * 2 + (box.face_normals.max(1) > 0.5)
    cad[: len(box.faces)] = box_side
    cz = n[len(box.faces):, 2]
    cad[len(box.faces):] = np.where(cz > 0.9, 6, np.where(cz < -0.9, 7, 8))
    cad_faces = [{"type": "plane", "part": 0, "params": {}} for _ in range(6)] + \
                [{"type": "plane", "part": 1, "params": {}}, {"type": "plane", "part": 1, "params": {}},
                 {"type": "cylinder", "part": 1, "params": {"radius": 8.0}}]
    return Mesh(V, F, face_part=part, face_cad_id=cad, part_names=["block", "post"], part_colors=PART_COLOURS,
                cad_faces=cad_faces)


def extracted_mesh(gt: Mesh) -> Mesh:
    import trimesh

    t = trimesh.Trimesh(gt.vertices, gt.faces, process=False)
    bump = OFFSET_MM * (gt.vertices[:, 0] > 0)  # only the post moves: errors 0 on the block, 0.5 mm on the post
    return Mesh(gt.vertices + t.vertex_normals * bump[:, None], gt.faces)


def gaussians(gt: Mesh, n: int = 1500) -> Gaussians:
    from splatbridge.nodes.report.colouring import surface_samples

    pts, fid = surface_samples(gt, n, seed=0)
    part = gt.face_part[fid]
    rgb = np.asarray(PART_COLOURS)[part]
    sh = ((rgb - 0.5) / 0.28209479177387814)[:, None, :].astype(np.float32)
    return Gaussians(pts, np.full((n, 3), np.log(1.5)), np.tile([1.0, 0, 0, 0], (n, 1)), np.full(n, 3.0), sh,
                     part, ["block", "post"])


def cameras(n: int = 4, size: int = 32) -> Cameras:
    """n cameras on a ring 30 degrees up, 90 mm from (0, 0, 12), looking at it (OpenCV w2c)."""
    target = np.array([0.0, 0, 12])
    w2c = []
    for i in range(n):
        a = 2 * np.pi * i / n
        eye = target + 90 * np.array([np.cos(a) * np.cos(0.5), np.sin(a) * np.cos(0.5), np.sin(0.5)])
        fwd = (target - eye) / np.linalg.norm(target - eye)
        right = np.cross(fwd, [0, 0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        m = np.eye(4)
        m[:3, :3] = np.stack([right, down, fwd])
        m[:3, 3] = -m[:3, :3] @ eye
        w2c.append(m)
    f = size / (2 * np.tan(np.radians(25)))
    return Cameras(np.stack(w2c), f, f, size / 2, size / 2, size, size)


def renders(cams: Cameras) -> RenderSet:
    C, H, W = len(cams), cams.height, cams.width
    yy, xx = np.mgrid[0:H, 0:W] / max(H, W)
    rgb = np.stack([np.stack([xx, yy, np.full_like(xx, c / C)], -1) for c in range(C)]).astype(np.float32)
    return RenderSet(rgb, np.ones((C, H, W), np.float32), cameras=cams)


def primitives_and_samples(mesh: Mesh) -> tuple[Primitives, SurfaceSamples]:
    import trimesh

    from splatbridge.nodes.report.colouring import surface_samples

    pts, fid = surface_samples(mesh, 2000, seed=1)
    t = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    normals = t.face_normals[fid]
    cyl = (pts[:, 0] > 0) & (np.abs(normals[:, 2]) < 0.9)
    items = [{"type": "plane", "params": {}, "inliers": np.flatnonzero(~cyl & (pts[:, 0] < 0)).tolist()},
             {"type": "cylinder", "params": {}, "inliers": np.flatnonzero(cyl).tolist()}]
    for it in items:
        it.update(n_inliers=len(it["inliers"]), rms=0.01)
    leftover = np.flatnonzero(~cyl & (pts[:, 0] > 0)).tolist()
    return Primitives(items, n_points=len(pts), leftover=leftover), SurfaceSamples(pts, normals, face_id=fid.astype(np.int32))


def brep() -> BRep:
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt

    from splatbridge.cad_io import read_step_shape  # noqa: F401  (BRep.save writes through cad_io)

    box = BRepPrimAPI_MakeBox(gp_Pnt(-25, -10, 0), 20, 20, 20).Shape()
    cyl = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(15, 0, 0), gp_Dir(0, 0, 1)), 8, 24).Shape()
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    comp = TopoDS_Compound()
    b = BRep_Builder()
    b.MakeCompound(comp)
    b.Add(comp, box)
    b.Add(comp, cyl)
    return BRep(comp, {"n_faces": 9, "is_solid": False, "face_types": {"plane": 8, "cylinder": 1}})


def image_metrics(n_views: int, test_every: int = 2) -> Metrics:
    rows = [{"view": i, "psnr": 30.0 - 4 * (i % test_every == 0), "held_out": i % test_every == 0}
            for i in range(n_views)]
    return Metrics({"psnr": 26.0, "psnr_train": 30.0}, tables={"views": rows})


def write_run(root: Path) -> Path:
    """Write the run dir; returns it."""
    root = Path(root)
    gt = gt_mesh()
    ext = extracted_mesh(gt)
    cams = cameras()
    prims, smp = primitives_and_samples(ext)
    arts = {"mesh": (gt, "cad.tessellate", {}), "cameras": (cams, "cameras.orbit", {"target": "mesh"}),
            "gt": (renders(cams), "render.mesh", {"mesh": "mesh", "cameras": "cameras"}),
            "fitted": (gaussians(gt), "fit.gaussians", {"cameras": "cameras", "target": "gt"}),
            "repaired": (ext, "repair.watertight", {}),
            "rsamples": (smp, "reverse.mesh_samples", {"mesh": "repaired"}),
            "primitives": (prims, "reverse.primitives", {"samples": "rsamples"}),
            "brep": (brep(), "reverse.brep", {"primitives": "primitives", "samples": "rsamples"}),
            "images": (image_metrics(len(cams)), "evaluate.images", {"target": "gt"}),
            "geometry": (Metrics({"chamfer_l1": 0.25}), "evaluate.mesh", {"pred": "repaired", "reference": "mesh"})}
    nodes = {}
    for name, (art, op, inputs) in arts.items():
        d = root / "outputs" / name
        d.mkdir(parents=True, exist_ok=True)
        art.save(d)
        nodes[name] = {"op": op, "hit": False, "seconds": 0.0, "inputs": inputs, "output_type": type(art).__name__,
                       "key": f"{name}-not-in-any-cache", "status": "ok"}
    (root / "run.json").write_text(json.dumps({"graph": "tiny", "run_dir": str(root), "outputs": list(arts),
                                               "nodes": nodes}, indent=1))  # graph order, as the runner writes it
    return root


if __name__ == "__main__":  # python tests/nodes/view/tiny_run.py DIR
    import sys

    print(write_run(Path(sys.argv[1])))
    print(json.dumps(sorted(p.name for p in (Path(sys.argv[1]) / "outputs").iterdir())))
