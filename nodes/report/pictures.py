"""Pictures of the back half of the bridge, rendered offline with the project's own ``render.mesh``: the
extracted mesh beside the ground truth with its error colour and colour bar, the primitives and the B-rep
coloured by surface type beside the CAD faces by type, and the type confusion matrix. PNG bytes each."""

from __future__ import annotations

import numpy as np

from splatbridge.artifacts import Cameras, Mesh, Primitives, SurfaceSamples

from . import colouring
from .figures import _png

PICTURE_PX = 320  # rendered view size (square); 2x2 supersampled
VIEW_DIRECTIONS = ((35.0, 30.0), (215.0, 30.0))  # (azimuth, elevation) in degrees, front and back
FOV_DEG = 40.0


def picture_cameras(mesh: Mesh, size: int = PICTURE_PX) -> Cameras:
    """Two cameras looking at ``mesh``'s bbox centre from the front-left and the back-right, 30 degrees up, each
    as close as lets every vertex (a subsample) fall inside 95 % of the field of view."""
    from splatbridge.nodes.cameras.orbit import FRAME_AXES, look_at

    V = mesh.vertices[:: max(1, len(mesh.vertices) // 4000)]
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    c = (lo + hi) / 2
    e1, e2, up = (np.asarray(a, np.float64) for a in FRAME_AXES[mesh.frame])
    t = np.tan(np.radians(FOV_DEG) / 2) * 0.95
    w2c = []
    for az, el in VIEW_DIRECTIONS:
        a, e = np.radians(az), np.radians(el)
        d = np.cos(e) * (np.cos(a) * e1 + np.sin(a) * e2) + np.sin(e) * up
        rel = V - c
        axial = rel @ d  # towards the camera
        lateral = np.linalg.norm(rel - axial[:, None] * d, axis=1)
        dist = float(np.max(axial + lateral / t)) if len(V) else 1.0
        w2c.append(look_at(c + max(dist, 1e-9) * d, c, up))
    f = size / (2 * np.tan(np.radians(FOV_DEG) / 2))
    return Cameras(np.stack(w2c), f, f, size / 2, size / 2, size, size, frame=mesh.frame)


def _render(mesh: Mesh, cams: Cameras, color_source: str) -> np.ndarray:
    """(C, H, W, 3) RGB on white, via render.mesh (fixed light, 2x2 supersampling)."""
    from splatbridge.nodes.render.mesh_render import render_mesh

    rs = render_mesh(mesh, cams, background=(1.0, 1.0, 1.0), color_source=color_source, supersample=2, light="fixed")
    return np.clip(rs.rgb, 0, 1)


def _grid(columns: list[tuple[str, np.ndarray]], *, legend=None, colorbar=None, suptitle: str = "") -> bytes:
    """Rows = views, columns = (title, (C, H, W, 3) images); optional type legend or (vmax, label) colour bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    C = len(columns[0][1])
    fig, axes = plt.subplots(C, len(columns), figsize=(3.2 * len(columns) + (1.0 if colorbar else 0), 3.2 * C),
                             squeeze=False)
    for j, (title, imgs) in enumerate(columns):
        for i in range(C):
            axes[i, j].imshow(imgs[i])
            axes[i, j].set_xticks([])
            axes[i, j].set_yticks([])
        axes[0, j].set_title(title, fontsize=10)
    for i in range(C):
        axes[i, 0].set_ylabel(f"view {i + 1}")
    if legend:
        from matplotlib.patches import Patch

        fig.legend(handles=[Patch(facecolor=colouring.TYPE_COLOURS[t], edgecolor="#333", label=t) for t in legend],
                   loc="lower center", ncol=min(len(legend), 8), frameon=False, bbox_to_anchor=(0.5, -0.02))
    if colorbar:
        vmax, label = colorbar
        sm = matplotlib.cm.ScalarMappable(cmap=colouring.ERROR_CMAP, norm=matplotlib.colors.Normalize(0, vmax))
        cb = fig.colorbar(sm, ax=axes[:, -1].tolist(), fraction=0.05, pad=0.03, extend="max")
        cb.set_label(label)
    if suptitle:
        fig.suptitle(suptitle, fontsize=11)
    return _png(fig)


def mesh_error_picture(reference: Mesh, extracted: Mesh) -> tuple[bytes, dict]:
    """GT (part colours) | extracted mesh coloured by its distance to the GT surface, with the colour bar."""
    err = colouring.distance_to_surface(extracted.vertices, reference)
    rgb, vmax = colouring.error_colours(err)
    cams = picture_cameras(reference)
    gt = _render(reference, cams, "part" if reference.part_colors or len(reference.part_names) > 1 else "auto")
    ex = _render(colouring.coloured_mesh(extracted, rgb), cams, "vertex")
    u = reference.units
    stats = {"mean": float(err.mean()), "p98": vmax, "max": float(err.max()), "units": u}
    png = _grid([("ground truth (parts)", gt), ("extracted: distance to GT", ex)],
                colorbar=(vmax, f"distance to the GT surface ({u}); top = 98th percentile"),
                suptitle=f"extracted vs GT: mean {stats['mean']:.3g} {u}, p98 {vmax:.3g} {u}, max {stats['max']:.3g} {u}")
    return png, stats


def _present(types) -> list[str]:
    s = set(np.asarray(types, dtype=object).tolist())
    return [t for t in colouring.TYPE_ORDER if t in s]


def primitives_picture(reference: Mesh | None, extracted: Mesh, samples: SurfaceSamples,
                       primitives: Primitives) -> bytes:
    """CAD faces by type (when the GT has them) | the extracted mesh coloured by its fitted primitive's type."""
    types = colouring.face_types_from_primitives(extracted, samples, primitives)
    cams = picture_cameras(reference if reference is not None else extracted)
    cols, legend = [], set(_present(types))
    if reference is not None and reference.cad_faces:
        gt_types = reference.face_surface_type
        cols.append(("CAD faces by type (GT)", _render(colouring.typed_mesh(reference, gt_types), cams, "part")))
        legend |= set(_present(gt_types))
    cols.append((f"primitives by type ({len(primitives.items)} fitted)",
                 _render(colouring.typed_mesh(extracted, types), cams, "part")))
    return _grid(cols, legend=[t for t in colouring.TYPE_ORDER if t in legend])


def brep_picture(reference: Mesh | None, brep_shape) -> tuple[bytes, dict]:
    """CAD faces by type (GT) | the reverse-engineered B-rep, tessellated, coloured by its faces' surface type."""
    m = colouring.brep_mesh(brep_shape, units=reference.units if reference is not None else "mm",
                            frame=reference.frame if reference is not None else "z_up")
    types = m.face_surface_type
    cams = picture_cameras(reference if reference is not None else m)
    cols, legend = [], set(_present(types))
    if reference is not None and reference.cad_faces:
        gt_types = reference.face_surface_type
        cols.append(("CAD faces by type (GT)", _render(colouring.typed_mesh(reference, gt_types), cams, "part")))
        legend |= set(_present(gt_types))
    n_faces = len(m.cad_faces)
    cols.append((f"B-rep by face type ({n_faces} faces)", _render(colouring.typed_mesh(m, types), cams, "part")))
    counts = {t: sum(1 for f in m.cad_faces if f["type"] == t) for t in _present([f["type"] for f in m.cad_faces])}
    return _grid(cols, legend=[t for t in colouring.TYPE_ORDER if t in legend]), counts


def confusion_picture(rows: list[dict]) -> tuple[bytes, dict] | None:
    """Area-weighted type confusion (rows: CAD face type, columns: the type of the primitive that took the
    face, 'none' if no primitive did), each row normalised to 1, annotated with the area share."""
    true, pred, m = colouring.confusion(rows, weight="area")
    if not true:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    share = m / np.maximum(m.sum(1, keepdims=True), 1e-300)
    counts = colouring.confusion(rows, weight="")[2]
    fig, ax = plt.subplots(figsize=(1.1 * len(pred) + 2.2, 0.8 * len(true) + 1.6))
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(true)):
        for j in range(len(pred)):
            ax.text(j, i, f"{share[i, j]:.2f}\n({int(counts[i, j])})", ha="center", va="center", fontsize=8,
                    color="white" if share[i, j] > 0.6 else "#222")
    ax.set_xticks(range(len(pred)))
    ax.set_xticklabels(pred)
    ax.set_yticks(range(len(true)))
    ax.set_yticklabels(true)
    ax.set_xlabel("fitted primitive type")
    ax.set_ylabel("CAD face type (GT)")
    diag = sum(m[i, pred.index(t)] for i, t in enumerate(true) if t in pred)
    acc = float(diag / max(m.sum(), 1e-300))
    ax.set_title(f"Type confusion (area share per row; face counts) - area accuracy {acc:.2f}", fontsize=10)
    return _png(fig), {"area_accuracy": acc, "true": true, "pred": pred}
