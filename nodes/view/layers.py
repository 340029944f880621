"""Artifacts -> layers of `splatbridge view`: Gaussians as splats (R S² Rᵀ covariances, SH degree 0 colour),
meshes by part or by their distance to the ground truth, samples and primitives as points by part / type,
B-rep faces by surface type, cameras and renders as frustums with images (held-out views red)."""

from __future__ import annotations

import math

import numpy as np

from splatbridge import InputError
from splatbridge.nodes.report import colouring

from .scene import FRUSTUM_SCALE, HELD_OUT_RGB, MAX_IMAGE_PX, POINT_SIZE, TRAIN_RGB, Item, Layer, bbox_of, Lazy, safe_name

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
        items.append(_sub_mesh(f"{name}/{safe_name(pname)}", mesh, sel, cols[p], [(pname, cols[p])]))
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
            items.append(Item(f"{name}/{safe_name(str(lab))}", "points",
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


# --------------------------------------------------------------------------------------------------------------
# one artifact -> one layer


class Context:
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


def layer_for(name: str, art, ctx: Context, diag_hint: float, *, op: str = "", origin: str = "file") -> tuple[Layer, np.ndarray | None]:
    """(Layer, bbox or None) for one artifact."""
    from splatbridge.artifacts import (BRep, Cameras, CadModel, Gaussians, Mesh, Metrics, Primitives, RenderSet,
                                       Report, SurfaceSamples)

    L = Layer(name, "other", op, origin)
    diag = lambda: diag_hint  # noqa: E731  (the scene's, known once every layer is loaded)
    if isinstance(art, Lazy):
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
        return L, bbox_of(art.means)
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
        return L, bbox_of(art.vertices)
    if isinstance(art, SurfaceSamples):
        L.kind = "samples"
        part = art.part_id if art.part_id is not None else np.zeros(len(art.points), np.int32)
        names = art.part_names if getattr(art, "part_names", None) else [f"part{i}" for i in range(int(part.max()) + 1)]
        cols = _part_rgb(names, None)
        L.build = lambda: points_items(name, art.points, np.asarray(names, dtype=object)[np.clip(part, 0, len(names) - 1)],
                                       dict(zip(names, cols)), diag())
        L.info = {"points": len(art.points)}
        return L, bbox_of(art.points)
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
        return L, bbox_of(smp.points)
    if isinstance(art, BRep):
        L.kind = "brep"
        L.info = {k: art.info[k] for k in ("n_faces", "is_solid", "is_valid", "face_types") if k in art.info}
        L.build = lambda: brep_items(name, art.shape, L)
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
        return L, bbox_of(np.linalg.inv(art.w2c)[:, :3, 3])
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


def brep_items(name: str, shape, layer: Layer) -> list[Item]:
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
        items.append(_sub_mesh(f"{name}/{safe_name(label)}", m, np.ones(len(m.faces), bool), cols[p], [(label, cols[p])]))
    return items
