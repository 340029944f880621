"""What `splatbridge view` shows: a run dir or a single file turned into layers (one per node output or file),
each a list of drawable items (splats, meshes, point clouds, camera frustums, GLB) as plain numpy data.

No viser here, so the scene can be built and tested without a browser. A run dir's graph outputs load from
``outputs/<node>/``; the other nodes named in ``run.json`` load from the cache by their key when the cache
holds them. Items are built lazily (``Layer.items()``), so hidden layers cost nothing at startup.
"""

from __future__ import annotations

import atexit
import json
import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from splatbridge import InputError
from splatbridge.nodes.report import colouring

MAX_IMAGE_PX = 256  # frustum images are downscaled to this longest side (startup and websocket size)
FRUSTUM_SCALE = 0.06  # frustum size as a fraction of the scene's bbox diagonal
POINT_SIZE = 0.004  # point-cloud point size as a fraction of the bbox diagonal
HELD_OUT_RGB = (214, 39, 40)  # frustums of held-out (test) views
TRAIN_RGB = (40, 40, 40)
# the layer shown at startup: the first output of the first kind in this list (others start hidden)
STARTUP_PRIORITY = ("gaussians", "mesh_error", "mesh", "brep", "samples", "primitives", "cad_model", "glb")
FILE_KINDS = ".ply (3DGS or mesh), .glb/.gltf, .step/.stp, transforms.json, an artifact folder or a run dir"


@dataclass
class Item:
    """One scene node. kind: splats | mesh | points | frustums | glb; data holds its numpy arrays."""

    name: str
    kind: str
    data: dict
    legend: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)


@dataclass
class Layer:
    """One node output (or one file) under one toggle; ``build()`` makes its items on first use."""

    name: str
    kind: str  # gaussians | mesh | mesh_error | brep | samples | primitives | cameras | renders | metrics | ...
    op: str = ""
    origin: str = "file"  # outputs | cache | file
    build: Callable[[], list[Item]] | None = None
    notes: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)  # metric values etc. shown as text
    visible: bool = False
    _items: list[Item] | None = None

    def items(self) -> list[Item]:
        if self._items is None:
            self._items = self.build() if self.build is not None else []
        return self._items


@dataclass
class Scene:
    title: str
    layers: list[Layer]
    frame: str = "z_up"
    bbox: np.ndarray | None = None  # (2, 3) min/max of the geometry, scene units
    camera_centres: np.ndarray | None = None  # (C, 3) every camera of the run: the start view avoids them

    @property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.bbox[1] - self.bbox[0])) if self.bbox is not None else 1.0


# --------------------------------------------------------------------------------------------------------------
# artifacts -> items


def _quat_to_rot(q: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz -> (N, 3, 3)."""
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    w, x, y, z = q.T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], 1).reshape(-1, 3, 3)


def splat_data(g) -> dict:
    """Gaussians -> viser's splat inputs: centers (N,3), covariances (N,3,3) = R S² Rᵀ, rgbs from SH degree 0
    (0.5 + C0·f_dc, clamped), opacities sigmoid(logit) (N,1), plus part ids and names for the part filter."""
    from splatbridge.artifacts import SH_C0

    R = _quat_to_rot(np.asarray(g.quats, np.float64))
    s2 = np.exp(2.0 * np.asarray(g.log_scales, np.float64))
    cov = np.einsum("nij,nj,nkj->nik", R, s2, R)
    rgb = np.clip(0.5 + SH_C0 * np.asarray(g.sh[:, 0], np.float64), 0.0, 1.0)
    opa = 1.0 / (1.0 + np.exp(-np.asarray(g.logit_opacities, np.float64)))
    part = np.zeros(len(g.means), np.int32) if g.part_id is None else np.asarray(g.part_id, np.int32)
    names = list(g.part_names) if g.part_names else ["part"]
    if part.size and part.max() >= len(names):
        names += [f"part{i}" for i in range(len(names), int(part.max()) + 1)]
    return {"centers": np.asarray(g.means, np.float32), "covariances": cov.astype(np.float32),
            "rgbs": rgb.astype(np.float32), "opacities": opa.reshape(-1, 1).astype(np.float32),
            "part_id": part, "part_names": names}


_TAB10 = ((0.122, 0.467, 0.706), (1.0, 0.498, 0.055), (0.173, 0.627, 0.173), (0.839, 0.153, 0.157),
          (0.580, 0.404, 0.741), (0.549, 0.337, 0.294), (0.890, 0.467, 0.761), (0.498, 0.498, 0.498),
          (0.737, 0.741, 0.133), (0.090, 0.745, 0.812))  # = report.figures.part_palette's first 10, no matplotlib


def _part_rgb(names: list[str], colours) -> list[tuple[float, float, float]]:
    if colours is not None and len(colours) >= len(names):
        return [tuple(float(c) for c in col[:3]) for col in colours[:len(names)]]
    if len(names) <= len(_TAB10):
        return list(_TAB10[:len(names)])
    from splatbridge.nodes.report.figures import part_palette

    return [tuple(map(float, c)) for c in part_palette(len(names))]


def mesh_part_items(name: str, mesh) -> list[Item]:
    """One mesh node per part, in the part's colour."""
    cols = _part_rgb(mesh.part_names, mesh.part_colors)
    items = []
    for p, pname in enumerate(mesh.part_names):
        sel = mesh.face_part == p
        if not sel.any():
            continue
        items.append(_sub_mesh(f"{name}/{_safe(pname)}", mesh, sel, cols[p], [(pname, cols[p])]))
    return items


def mesh_type_items(name: str, mesh, face_types) -> list[Item]:
    """One mesh node per surface / primitive type, in TYPE_COLOURS."""
    face_types = np.asarray(face_types, dtype=object)
    items = []
    for t in colouring.TYPE_ORDER:
        sel = face_types == t
        if sel.any():
            c = colouring.TYPE_COLOURS[t]
            items.append(_sub_mesh(f"{name}/{t}", mesh, sel, c, [(f"{t} ({int(sel.sum())} triangles)", c)]))
    return items


def _sub_mesh(name: str, mesh, sel: np.ndarray, rgb, legend) -> Item:
    F = mesh.faces[sel]
    used, inv = np.unique(F, return_inverse=True)
    return Item(name, "mesh", {"vertices": mesh.vertices[used].astype(np.float32),
                               "faces": inv.reshape(-1, 3).astype(np.uint32), "color": rgb}, legend)


def mesh_error_items(name: str, mesh, reference, ref_name: str) -> tuple[list[Item], dict]:
    """The mesh with per-vertex colour = distance to the reference surface (viridis, 0 .. 98th percentile)."""
    err = colouring.distance_to_surface(mesh.vertices, reference)
    rgb, vmax = colouring.error_colours(err)
    info = {"error_to": ref_name, "error_mean": float(err.mean()), "error_p98": vmax, "error_max": float(err.max()),
            "units": mesh.units}
    legend = [(f"0 {mesh.units}", tuple(colouring.error_colours(np.array([0.0]), vmax)[0][0])),
              (f"{vmax / 2:.3g} {mesh.units}", tuple(colouring.error_colours(np.array([vmax / 2]), vmax)[0][0])),
              (f"≥ {vmax:.3g} {mesh.units} (98th pct)", tuple(colouring.error_colours(np.array([vmax]), vmax)[0][0]))]
    item = Item(f"{name}/error", "mesh", {"vertices": mesh.vertices.astype(np.float32),
                                          "faces": mesh.faces.astype(np.uint32), "vertex_rgb": rgb.astype(np.float32)},
                legend)
    return [item], info


def points_items(name: str, points: np.ndarray, labels: np.ndarray, colours: dict, diag: float) -> list[Item]:
    items = []
    for lab, c in colours.items():
        sel = labels == lab
        if sel.any():
            items.append(Item(f"{name}/{_safe(str(lab))}", "points",
                              {"points": points[sel].astype(np.float32), "color": c, "point_size": POINT_SIZE * diag},
                              [(f"{lab} ({int(sel.sum())} points)", c)]))
    return items


def frustum_items(name: str, cams, images: np.ndarray | None, held_out: np.ndarray | None, diag: float) -> list[Item]:
    """One frustum per camera (OpenCV axes, as viser wants), with its image when given."""
    c2w = np.linalg.inv(cams.w2c)
    views = []
    for i in range(len(cams)):
        img = None
        if images is not None and i < len(images):
            img = _thumbnail(images[i])
        fov = 2.0 * math.atan(cams.height / (2.0 * cams.fy[i]))
        held = bool(held_out[i]) if held_out is not None and i < len(held_out) else False
        views.append({"R": c2w[i, :3, :3], "t": c2w[i, :3, 3], "fov": fov, "aspect": cams.width / cams.height,
                      "image": img, "held_out": held, "label": cams.names[i] if cams.names else str(i)})
    legend = [("training view", tuple(c / 255 for c in TRAIN_RGB))]
    if held_out is not None and np.any(held_out):
        legend.append(("held-out view", tuple(c / 255 for c in HELD_OUT_RGB)))
    return [Item(f"{name}/frustums", "frustums", {"views": views, "scale": FRUSTUM_SCALE * diag}, legend)]


def _thumbnail(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img)
    if a.dtype != np.uint8:
        a = (np.clip(a, 0, 1) * 255).round().astype(np.uint8)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, -1)
    a = a[..., :3]
    step = max(1, int(math.ceil(max(a.shape[:2]) / MAX_IMAGE_PX)))
    return np.ascontiguousarray(a[::step, ::step])


def _safe(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s) or "_"


def _bbox(points: np.ndarray) -> np.ndarray | None:
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[:: max(1, len(pts) // 50000)]  # a strided subset: percentiles barely move, startup stays fast
    pts = pts[np.all(np.isfinite(pts), 1)]
    if not len(pts):
        return None
    return np.stack([np.percentile(pts, 0.5, 0), np.percentile(pts, 99.5, 0)]) if len(pts) > 1000 else \
        np.stack([pts.min(0), pts.max(0)])


def _union(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return np.stack([np.minimum(a[0], b[0]), np.maximum(a[1], b[1])])


# --------------------------------------------------------------------------------------------------------------
# one artifact -> one layer


class _Context:
    """What a layer may need from the others: the reference mesh, samples behind primitives, renders, held-out."""

    def __init__(self, artifacts: dict, record: dict | None):
        self.artifacts = artifacts  # node name -> Artifact (loaded)
        self.nodes = (record or {}).get("nodes", {})

    def inputs(self, name: str) -> dict:
        return self.nodes.get(name, {}).get("inputs", {}) or {}

    def reference_mesh(self, name: str):
        """(node name, Mesh) of the ground truth to colour ``name``'s error against, or (None, None)."""
        from splatbridge.artifacts import Mesh

        for n, info in self.nodes.items():  # an evaluate.mesh node names it: its `reference` input
            ins = info.get("inputs") or {}
            if "reference" in ins and isinstance(self.artifacts.get(ins["reference"]), Mesh):
                if ins["reference"] != name:
                    return ins["reference"], self.artifacts[ins["reference"]]
        for n, info in self.nodes.items():  # else the tessellated CAD
            if info.get("op") == "cad.tessellate" and n != name and isinstance(self.artifacts.get(n), Mesh):
                return n, self.artifacts[n]
        return None, None

    def held_out(self, n_views: int) -> np.ndarray | None:
        from splatbridge.artifacts import Metrics

        for art in self.artifacts.values():
            if isinstance(art, Metrics) and "views" in art.tables:
                rows = art.tables["views"]
                if len(rows) == n_views and all("held_out" in r for r in rows):
                    return np.array([bool(r["held_out"]) for r in rows])
        return None

    def images_for(self, cams) -> np.ndarray | None:
        """RGB of a RenderSet rendered from these cameras (the GT renders first)."""
        from splatbridge.artifacts import RenderSet

        cands = [(0 if self.nodes.get(n, {}).get("op") == "render.mesh" else 1, n, a)
                 for n, a in self.artifacts.items() if isinstance(a, RenderSet)]
        for _, _, rs in sorted(cands, key=lambda t: (t[0], t[1])):
            if len(rs) == len(cams) and rs.cameras is not None and np.allclose(rs.cameras.w2c, cams.w2c):
                return rs.rgb
        return None

    def samples_for(self, name: str):
        from splatbridge.artifacts import SurfaceSamples

        s = self.inputs(name).get("samples")
        art = self.artifacts.get(s) if s else None
        return art if isinstance(art, SurfaceSamples) else None


def layer_for(name: str, art, ctx: _Context, diag_hint: float, *, op: str = "", origin: str = "file") -> tuple[Layer, np.ndarray | None]:
    """(Layer, bbox or None) for one artifact."""
    from splatbridge.artifacts import (BRep, Cameras, CadModel, Gaussians, Mesh, Metrics, Primitives, RenderSet,
                                       Report, SurfaceSamples)

    L = Layer(name, "other", op, origin)
    diag = lambda: diag_hint  # noqa: E731  (the scene's, known once every layer is loaded)
    if isinstance(art, _Lazy):
        L.kind = art.kind
        L.notes.append("loads when shown")

        def build_lazy():
            inner, _ = layer_for(name, art.load(), ctx, diag_hint, op=op, origin=origin)
            L.info, L.notes = inner.info, inner.notes
            return inner.items()
        L.build = build_lazy
        return L, None
    if isinstance(art, Gaussians):
        L.kind = "gaussians"
        L.info = {"gaussians": len(art), "sh_degree": art.sh_degree, "parts": len(art.part_names)}
        def build(g=art):
            data = splat_data(g)
            return [Item(f"{name}/splats", "splats", data)]  # colours are the fitted SH; parts: the part filter
        L.build = build
        return L, _bbox(art.means)
    if isinstance(art, Mesh):
        ref_name, ref = ctx.reference_mesh(name)
        if ref is not None:
            L.kind = "mesh_error"

            def build(a=art, r=ref, rn=ref_name):
                items, info = mesh_error_items(name, a, r, rn)
                L.info.update(info)
                return items
            L.build = build
            L.notes.append(f"colour: distance to '{ref_name}' (the reference surface)")
        else:
            L.kind = "mesh"
            has_types = bool(art.cad_faces) and np.any(art.face_cad_id >= 0)
            L.build = (lambda: mesh_part_items(name, art)) if len(art.part_names) > 1 or not has_types \
                else (lambda: mesh_type_items(name, art, art.face_surface_type))
            if has_types:
                L.info["face types"] = ", ".join(sorted(set(f.get("type", "other") for f in art.cad_faces)))
        L.info.update({"vertices": len(art.vertices), "faces": len(art.faces), "parts": len(art.part_names)})
        return L, _bbox(art.vertices)
    if isinstance(art, SurfaceSamples):
        L.kind = "samples"
        part = art.part_id if art.part_id is not None else np.zeros(len(art.points), np.int32)
        names = art.part_names if getattr(art, "part_names", None) else [f"part{i}" for i in range(int(part.max()) + 1)]
        cols = _part_rgb(names, None)
        L.build = lambda: points_items(name, art.points, np.asarray(names, dtype=object)[np.clip(part, 0, len(names) - 1)],
                                       dict(zip(names, cols)), diag())
        L.info = {"points": len(art.points)}
        return L, _bbox(art.points)
    if isinstance(art, Primitives):
        L.kind = "primitives"
        L.info = {"primitives": len(art.items), **{t: sum(1 for it in art.items if it["type"] == t)
                                                   for t in colouring.TYPE_ORDER if any(it["type"] == t for it in art.items)}}
        smp = ctx.samples_for(name)
        if smp is None or (art.n_points and art.n_points != len(smp.points)):
            L.notes.append("the samples these primitives were fitted to are not in the run dir or the cache: "
                           "nothing to colour")
            return L, None
        L.build = lambda: points_items(name, smp.points, colouring.point_types(art, len(smp.points)),
                                       {t: colouring.TYPE_COLOURS[t] for t in colouring.TYPE_ORDER}, diag())
        L.notes.append(f"points of '{ctx.inputs(name).get('samples')}' coloured by the type of their primitive")
        return L, _bbox(smp.points)
    if isinstance(art, BRep):
        L.kind = "brep"
        L.info = {k: art.info[k] for k in ("n_faces", "is_solid", "is_valid", "face_types") if k in art.info}
        L.build = lambda: _brep_items(name, art.shape, L)
        return L, None
    if isinstance(art, CadModel):
        L.kind = "cad_model"
        L.info = {"parts": len(art.parts), "name": art.name}
        L.build = lambda: _cad_items(name, art)
        return L, None
    if isinstance(art, Cameras):
        L.kind = "cameras"
        L.info = {"cameras": len(art), "size": f"{art.width}x{art.height}"}
        L.build = lambda: frustum_items(name, art, ctx.images_for(art), ctx.held_out(len(art)), diag())
        return L, _bbox(np.linalg.inv(art.w2c)[:, :3, 3])
    if isinstance(art, RenderSet):
        L.kind = "renders"
        L.info = {"views": len(art), "size": f"{art.rgb.shape[2]}x{art.rgb.shape[1]}"}
        if art.cameras is None:
            L.notes.append("renders without cameras: no frustums to place")
            return L, None
        L.build = lambda: frustum_items(name, art.cameras, art.rgb, ctx.held_out(len(art)), diag())
        return L, None
    if isinstance(art, Metrics):
        L.kind = "metrics"
        L.info = {k: v for k, v in list(art.values.items())[:16]}
        return L, None
    if isinstance(art, Report):
        L.kind = "report"
        L.notes.append("the HTML report: open outputs/report/report.html in a browser")
        return L, None
    L.notes.append(f"{type(art).__name__}: nothing to draw")
    return L, None


def _brep_items(name: str, shape, layer: Layer) -> list[Item]:
    try:
        m = colouring.brep_mesh(shape)
    except InputError as exc:
        layer.notes.append(str(exc))
        return []
    return mesh_type_items(name, m, m.face_surface_type)


def _cad_items(name: str, cad) -> list[Item]:
    items = []
    cols = _part_rgb(cad.labels, cad.colors)
    for p, (part, label) in enumerate(zip(cad.parts, cad.labels)):
        try:
            m = colouring.brep_mesh(part, units=cad.units, frame=cad.frame)
        except InputError:
            continue
        items.append(_sub_mesh(f"{name}/{_safe(label)}", m, np.ones(len(m.faces), bool), cols[p], [(label, cols[p])]))
    return items


# --------------------------------------------------------------------------------------------------------------
# paths -> scenes


def _read_step(path: Path):
    """A STEP file's shape as a TopoDS_Shape, with OCP only (build123d takes seconds to import)."""
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.STEPControl import STEPControl_Reader

    if not path.exists() or path.stat().st_size == 0:
        raise InputError(f"{path}: {'empty' if path.exists() else 'no such'} STEP file")
    r = STEPControl_Reader()
    if r.ReadFile(str(path)) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError(f"{path}: not a readable STEP file")
    if r.TransferRoots() == 0 or r.OneShape().IsNull():
        raise InputError(f"{path}: the STEP file contains no shapes")
    return r.OneShape()


def _ply_header(path: Path) -> str:
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if not head.startswith(b"ply"):
        raise InputError(f"{path}: not a PLY file (no 'ply' magic)")
    end = head.find(b"end_header")
    if end < 0:
        raise InputError(f"{path}: PLY header has no end_header in its first 64 KiB")
    return head[:end].decode("ascii", "replace")


def load_file_artifact(path: Path):
    """(artifact or raw dict, kind note) for a single file another tool may have written."""
    from splatbridge.artifacts import Gaussians, Mesh, SurfaceSamples, read_gaussians_ply
    from splatbridge.artifacts.cameras import read_transforms_json

    suf = path.suffix.lower()
    if suf == ".ply":
        header = _ply_header(path)
        if "f_dc_0" in header:
            g = read_gaussians_ply(path)
            if (path.parent / "meta.json").exists() and path.name == "gaussians.ply":
                return Gaussians.load(path.parent)
            return g
        if path.name == "mesh.ply" and (path.parent / "meta.json").exists():
            return Mesh.load(path.parent)
        if path.name == "samples.ply" and (path.parent / "meta.json").exists():
            return SurfaceSamples.load(path.parent)
        import trimesh

        try:
            t = trimesh.load(str(path), process=False, force="mesh")
        except Exception as exc:  # trimesh raises many types on bad input
            raise InputError(f"{path}: not a readable PLY ({type(exc).__name__}: {exc})") from None
        faces = np.asarray(getattr(t, "faces", np.zeros((0, 3))))
        if len(faces) == 0:
            raise InputError(f"{path}: PLY has neither 3DGS properties (f_dc_0 ...) nor faces; nothing to show")
        vc = None
        if getattr(t.visual, "kind", None) == "vertex":
            vc = np.asarray(t.visual.vertex_colors)
        return Mesh(np.asarray(t.vertices), faces, vertex_colors=vc)
    if suf in (".glb", ".gltf"):
        if suf == ".gltf":
            import trimesh

            return {"glb": trimesh.load(str(path)).export(file_type="glb")}
        data = path.read_bytes()
        if data[:4] != b"glTF":
            raise InputError(f"{path}: not a binary glTF (no 'glTF' magic)")
        return {"glb": data}
    if suf in (".step", ".stp"):
        return {"step": _read_step(path)}
    if suf == ".json" and path.name.endswith("transforms.json") or suf == ".json" and _is_transforms(path):
        cams = read_transforms_json(path)
        return {"cameras": cams, "images": _transforms_images(path)}
    raise InputError(f"{path}: cannot show '{suf or path.name}' files; splatbridge view opens {FILE_KINDS}")


def _is_transforms(path: Path) -> bool:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and "frames" in doc


def _transforms_images(path: Path) -> np.ndarray | None:
    """The frames' images (downscaled) when every file_path resolves, else None."""
    from PIL import Image

    doc = json.loads(path.read_text())
    out = []
    for fr in doc.get("frames", []):
        fp = fr.get("file_path")
        if not fp:
            return None
        cands = [path.parent / fp, path.parent / f"{fp}.png"]
        hit = next((c for c in cands if c.is_file()), None)
        if hit is None:
            return None
        with Image.open(hit) as im:
            im.thumbnail((MAX_IMAGE_PX, MAX_IMAGE_PX))
            out.append(np.asarray(im.convert("RGB")))
    if not out or len({a.shape for a in out}) != 1:
        return None
    return np.stack(out)


_ARTIFACT_FILES = {"gaussians.ply": "gaussians", "mesh.ply": "mesh", "samples.ply": "surface_samples",
                   "transforms.json": "cameras", "renders.npz": "render_set", "primitives.json": "primitives",
                   "brep.step": "brep", "model.step": "cad_model", "metrics.json": "metrics",
                   "report.html": "report"}


def _artifact_dir_kind(d: Path) -> str | None:
    for f, kind in _ARTIFACT_FILES.items():
        if (d / f).exists():
            return kind
    return None


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _fast_mesh(d: Path):
    """Mesh.load for the common case (binary little-endian, triangles only) by one np.frombuffer per element;
    plyfile builds one Python object per face (about 1 s per 100 k faces). None: use Mesh.load."""
    from splatbridge.artifacts import Mesh, read_json

    data = (d / "mesh.ply").read_bytes()
    end = data.find(b"end_header\n")
    if end < 0:
        return None
    lines = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        return None
    elements: list[tuple[str, int, list]] = []
    for ln in lines:
        t = ln.split()
        if t[:1] == ["element"]:
            elements.append((t[1], int(t[2]), []))
        elif t[:1] == ["property"] and elements:
            if t[1] == "list":
                if t[4] != "vertex_indices":
                    return None
                elements[-1][2].append(("_n", "<" + _PLY_TYPES[t[2]]))
                elements[-1][2].append(("vertex_indices", "<" + _PLY_TYPES[t[3]], (3,)))
            else:
                elements[-1][2].append((t[2], "<" + _PLY_TYPES[t[1]]))
    if [e[0] for e in elements] != ["vertex", "face"]:
        return None
    off = end + len(b"end_header\n")
    arrays = {}
    for name, n, fields in elements:
        dt = np.dtype(fields)
        arrays[name] = np.frombuffer(data, dt, n, off)
        off += dt.itemsize * n
    v, f = arrays["vertex"], arrays["face"]
    if len(f) and np.any(f["_n"] != 3):
        return None
    names = v.dtype.names
    meta = read_json(d / "meta.json")
    col = lambda a, ks: np.stack([a[k] for k in ks], 1) if all(k in a.dtype.names for k in ks) else None  # noqa: E731
    return Mesh(col(v, "xyz"), f["vertex_indices"], col(v, ("nx", "ny", "nz")),
                col(v, ("red", "green", "blue", "alpha")) if "red" in names else None,
                f["part_id"] if "part_id" in f.dtype.names else None,
                f["cad_face_id"] if "cad_face_id" in f.dtype.names else None,
                meta["part_names"], meta.get("part_colors"), meta.get("cad_faces", []), meta.get("units", "mm"),
                meta.get("frame", "z_up"))


def _load_artifact_dir(d: Path, kind: str):
    from splatbridge.artifacts import ARTIFACT_TYPES

    if kind == "mesh":
        m = _fast_mesh(d)
        if m is not None:
            return m

    if kind == "brep":  # OCP only: skip build123d's import
        from splatbridge.artifacts import BRep, read_json

        return BRep(_read_step(d / "brep.step"), read_json(d / "info.json") if (d / "info.json").exists() else {})
    if kind == "report":
        from splatbridge.artifacts import Report

        return Report({"report.html": (d / "report.html").read_bytes()})
    return ARTIFACT_TYPES[kind].load(d)


_KIND_OF_TYPE = {"Gaussians": "gaussians", "Mesh": "mesh", "SurfaceSamples": "surface_samples", "Cameras": "cameras",
                 "RenderSet": "render_set", "Primitives": "primitives", "BRep": "brep", "CadModel": "cad_model",
                 "Metrics": "metrics", "Report": "report", "Volume": "volume"}
SKIP_FROM_CACHE = {"volume"}  # dense grids: nothing to draw, costly to load
LAZY_KINDS = {"cad_model", "brep"}  # STEP: OCP (and build123d for assemblies) take seconds to import; loaded on first show


@dataclass
class _Lazy:
    kind: str
    load: Callable[[], object]


def open_run(run_dir: Path, cache_dir: str | Path | None = None, *, workers: int = 4) -> Scene:
    """Every node of ``run.json``: from outputs/<node>/ when written there, else from the cache by its key."""
    from concurrent.futures import ThreadPoolExecutor

    rec = json.loads((run_dir / "run.json").read_text())
    nodes = rec.get("nodes", {})
    cache = None
    try:
        from splatbridge.cache import Cache  # read-only use of the store the run wrote to

        cache = Cache(cache_dir)
        if not (Path(cache.root) / "keys").is_dir():
            cache = None
    except Exception:  # no usable cache: outputs only
        cache = None
    missing: dict[str, str] = {}
    tmp = Path(tempfile.mkdtemp(prefix="splatbridge-view-"))  # hard links to cache blobs, read-only use
    atexit.register(shutil.rmtree, tmp, True)

    def load(name: str):
        info = nodes[name]
        kind = _KIND_OF_TYPE.get(str(info.get("output_type")), None)
        out = run_dir / "outputs" / name
        src, origin = None, ""
        if out.is_dir():
            src, origin = out, "outputs"
            kind = _artifact_dir_kind(out) or kind
        elif kind in SKIP_FROM_CACHE:
            missing[name] = f"{info.get('output_type')}: nothing to draw"
            return name, None, ""
        elif cache is not None and info.get("key") and info.get("status", "ok") == "ok":
            m = cache.lookup(info["key"], verify=False)
            if m is not None:
                src, origin, kind = tmp / name, "cache", m.kind
                cache.materialize(m, src, link=True)
        if src is None or kind is None:
            missing[name] = "not in outputs/ and not in the cache" + (f" ({cache.root})" if cache else "")
            return name, None, ""
        if kind in LAZY_KINDS:  # loads when its toggle is first switched on
            return name, _Lazy(kind, lambda d=src, k=kind: _load_artifact_dir(d, k)), origin
        return name, _load_artifact_dir(src, kind), origin

    with ThreadPoolExecutor(workers) as pool:
        loaded = list(pool.map(load, list(nodes)))
    arts = {n: a for n, a, _ in loaded if a is not None}
    origins = {n: o for n, _, o in loaded}
    ctx = _Context(arts, rec)
    layers, bbox = [], None
    for n in nodes:
        if n in arts:
            L, bb = layer_for(n, arts[n], ctx, 1.0, op=nodes[n].get("op", ""), origin=origins[n])
            bbox = _union(bbox, bb) if L.kind not in ("cameras",) else bbox
        else:
            L = Layer(n, "missing", nodes[n].get("op", ""), "", notes=[missing.get(n, "not loaded")])
        layers.append(L)
    if bbox is None:
        bbox = next((b for b in (layer_for(n, a, ctx, 1.0)[1] for n, a in arts.items()) if b is not None), None)
    scene = Scene(f"{rec.get('graph', 'run')} · {run_dir}", layers, _frame_of(arts.values()), bbox)
    scene.camera_centres = _camera_centres(arts.values())
    _rebind_diag(scene, ctx)
    _choose_visible(scene, set(rec.get("outputs", [])))
    return scene


def _camera_centres(arts) -> np.ndarray | None:
    from splatbridge.artifacts import Cameras, RenderSet

    out = []
    for a in arts:
        cams = a if isinstance(a, Cameras) else (a.cameras if isinstance(a, RenderSet) else None)
        if cams is not None and len(cams):
            out.append(np.linalg.inv(cams.w2c)[:, :3, 3])
    return np.concatenate(out) if out else None


def _frame_of(arts) -> str:
    for a in arts:
        f = getattr(a, "frame", None)
        if f:
            return f
    return "z_up"


def _rebind_diag(scene: Scene, ctx: _Context) -> None:
    """Rebuild the layers' builders now that the scene size (for point / frustum sizes) is known."""
    d = scene.diagonal
    for i, L in enumerate(scene.layers):
        if L.kind in ("samples", "primitives", "cameras", "renders") and ctx.artifacts.get(L.name) is not None:
            new, _ = layer_for(L.name, ctx.artifacts[L.name], ctx, d, op=L.op, origin=L.origin)
            scene.layers[i] = new


def _choose_visible(scene: Scene, outputs: set[str]) -> None:
    drawable = [L for L in scene.layers if L.build is not None]
    for kind in STARTUP_PRIORITY:
        cands = [L for L in drawable if L.kind == kind]
        if cands:
            pick = [L for L in cands if L.name in outputs] or cands
            pick[-1].visible = True
            break
    cams = [L for L in drawable if L.kind == "cameras"] or [L for L in drawable if L.kind == "renders"]
    if cams:
        cams[0].visible = True


def open_path(path: str | Path, cache_dir: str | Path | None = None) -> Scene:
    """A run dir, an artifact folder (outputs/<node>) or one file -> Scene."""
    p = Path(path).expanduser()
    if not p.exists():
        raise InputError(f"{p}: no such file or directory")
    if p.is_dir():
        if (p / "run.json").is_file():
            return open_run(p, cache_dir)
        kind = _artifact_dir_kind(p)
        if kind is None:
            raise InputError(f"{p}: neither a run dir (no run.json) nor an artifact folder; splatbridge view opens {FILE_KINDS}")
        art = _load_artifact_dir(p, kind)
        ctx = _Context({p.name: art}, None)
        L, bb = layer_for(p.name, art, ctx, 1.0)
        scene = Scene(str(p), [L], _frame_of([art]), bb)
        if L.kind in ("samples", "primitives", "cameras", "renders"):
            scene.layers[0], _ = layer_for(p.name, art, ctx, scene.diagonal)
        scene.layers[0].visible = True
        return scene
    art = load_file_artifact(p)
    name = p.stem if p.name != "transforms.json" else "cameras"
    if isinstance(art, dict) and "glb" in art:
        L = Layer(name, "glb", origin="file", build=lambda: [Item(f"{_safe(name)}/glb", "glb", {"glb": art["glb"]})],
                  visible=True)
        return Scene(str(p), [L], "y_up", _glb_bbox(art["glb"]))
    if isinstance(art, dict) and "step" in art:
        m = None

        def build():
            nonlocal m
            return _brep_items(_safe(name), art["step"], L)
        L = Layer(name, "brep", origin="file", build=build, visible=True)
        L.items()  # the bbox comes from the tessellation
        pts = np.concatenate([it.data["vertices"] for it in L.items()]) if L.items() else np.zeros((0, 3))
        return Scene(str(p), [L], "z_up", _bbox(pts))
    if isinstance(art, dict) and "cameras" in art:
        cams = art["cameras"]
        bb = _bbox(np.linalg.inv(cams.w2c)[:, :3, 3])
        scene = Scene(str(p), [], cams.frame, bb)
        L = Layer(name, "cameras", origin="file", visible=True, info={"cameras": len(cams)},
                  build=lambda: frustum_items(_safe(name), cams, art["images"], None, scene.diagonal))
        if art["images"] is None:
            L.notes.append("images: not found beside transforms.json (frustums only)")
        scene.layers.append(L)
        return scene
    ctx = _Context({name: art}, None)
    L, bb = layer_for(_safe(name), art, ctx, 1.0)
    L.visible = True
    return Scene(str(p), [L], _frame_of([art]), bb)


def _glb_bbox(data: bytes) -> np.ndarray | None:
    import io

    import trimesh

    try:
        s = trimesh.load(io.BytesIO(data), file_type="glb")
        return np.asarray(s.bounds, np.float64)
    except Exception:  # the browser may still draw it; size the view by default then
        return None
