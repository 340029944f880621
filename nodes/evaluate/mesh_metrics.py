"""Mesh metrics against a reference surface: Chamfer, accuracy/completeness, F-score, normal consistency,
topology (watertight, manifold, Euler, genus, components) and triangle quality.

Two distance conventions, both reported, named by suffix:

- sample-to-sample (no suffix; DTU / Occupancy-Networks protocol): area-uniform samples of both surfaces,
  each sample's distance to the nearest *sample* of the other surface. Its own floor is the sample spacing
  (≈ 0.15 % of the diagonal at 100 k samples), so it cannot show progress below that.
- point-to-surface (suffix ``_p2s``): the same samples, each one's exact distance to the nearest point on
  the other mesh's *triangles* (Warp ``mesh_query_point_no_sign`` on a BVH). Its floor is 0 (a mesh
  against itself scores 0), so it keeps measuring below the sampling floor.

Samples are drawn with a fixed seed so a score is reproducible. Conventions (each also with ``_p2s``):

- ``chamfer_l1`` = ½ (mean accuracy + mean completeness), unsquared (DTU / ONet).
- ``chamfer_sq_sum`` = mean(acc²) + mean(comp²), the seed's squared-sum Chamfer.
- ``fscore_<t>`` at τ = t × the reference bbox diagonal: harmonic mean of precision (pred samples within τ
  of the reference) and recall (reference samples within τ of pred).
- ``normal_consistency`` = mean |cos| between each sample's face normal and its nearest neighbour's, both
  directions averaged (orientation-free).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
import warp as wp
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import Mesh, Metrics

_AREA_EPS = 1e-300  # faces with zero area are never sampled


def sample_surface(V: np.ndarray, F: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform samples: (n, 3) float64 points and (n,) int64 face indices."""
    tri = V[F]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    cdf = np.cumsum(area)
    fid = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right").clip(0, len(F) - 1)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    b0, b1, b2 = 1 - s, s * (1 - r2), s * r2
    t = tri[fid]
    return b0[:, None] * t[:, 0] + b1[:, None] * t[:, 1] + b2[:, None] * t[:, 2], fid


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _tag(frac: float) -> str:
    """0.01 -> '1pct', 0.005 -> '0p5pct'."""
    s = f"{100 * frac:g}".replace(".", "p")
    return f"{s}pct"


def topology(V: np.ndarray, F: np.ndarray) -> dict[str, float]:
    """Watertight / manifold / Euler / genus / components / boundary counts of a triangle mesh.

    watertight: every edge is shared by exactly two faces (trimesh's definition); winding_consistent: no
    directed edge appears twice (neighbouring faces agree on orientation). Other counts come from
    pymeshlab's topological measures.
    """
    import pymeshlab
    import trimesh

    out: dict[str, float] = {}
    if len(F) == 0:
        return {"watertight": False, "winding_consistent": False, "manifold": False, "euler": 0, "genus": -1, "components": 0,
                "boundary_edges": 0, "non_manifold_edges": 0, "non_manifold_vertices": 0, "holes": 0}
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    directed = np.unique(e, axis=0)
    closed = bool(trimesh.Trimesh(V, F, process=False).is_watertight)
    # consistently oriented: no directed edge appears twice
    oriented = len(directed) == len(e)
    out["watertight"] = closed
    out["winding_consistent"] = oriented
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(V, np.float64), np.asarray(F, np.int32)))
    try:
        ms.meshing_remove_unreferenced_vertices()
    except Exception:  # pymeshlab raises its own error type; nothing to remove is fine
        pass
    t = ms.get_topological_measures()
    out["manifold"] = bool(t["is_mesh_two_manifold"])
    Vn, En, Fn = t["vertices_number"], t["edges_number"], t["faces_number"]
    out["euler"] = int(Vn - En + Fn)
    out["components"] = int(t["connected_components_number"])
    out["boundary_edges"] = int(t["boundary_edges"])
    out["non_manifold_edges"] = int(t["non_two_manifold_edges"])
    out["non_manifold_vertices"] = int(t["non_two_manifold_vertices"])
    out["holes"] = int(t["number_holes"]) if out["manifold"] else -1
    out["genus"] = int(t["genus"]) if out["manifold"] else -1  # pymeshlab: -1 when undefined
    return out


DEGENERATE_EDGE_REL = 1e-9  # an edge shorter than this fraction of the bbox diagonal counts as zero length


def triangle_quality(V: np.ndarray, F: np.ndarray) -> dict[str, float]:
    """Edge-ratio (longest / shortest edge) and aspect ratio (pymeshlab inradius/circumradius, 1 = equilateral)."""
    import pymeshlab

    tri = V[F]
    L = np.stack([np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1), np.linalg.norm(tri[:, 2] - tri[:, 1], axis=1),
                  np.linalg.norm(tri[:, 0] - tri[:, 2], axis=1)], 1)
    # a zero-length edge (marching cubes emits a few) has no finite ratio: count those faces apart,
    # so one of them does not turn the mean into 1e300
    diag = float(np.linalg.norm(np.ptp(V, axis=0))) if len(V) else 0.0
    degenerate = L.min(1) <= DEGENERATE_EDGE_REL * max(diag, 1e-300)
    ratio = L.max(1)[~degenerate] / L.min(1)[~degenerate]
    if not len(ratio):
        ratio = np.array([np.inf])
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(V, np.float64), np.asarray(F, np.int32)))
    ms.compute_scalar_by_aspect_ratio_per_face(metric="inradius/circumradius")
    q = np.asarray(ms.current_mesh().face_scalar_array(), np.float64)
    q = q[np.isfinite(q)]
    return {
        "edge_ratio_mean": float(ratio.mean()), "edge_ratio_p95": float(np.percentile(ratio, 95)),
        "edge_ratio_max": float(ratio.max()), "degenerate_faces": int(degenerate.sum()),
        "aspect_ratio_mean": float(q.mean()) if len(q) else float("nan"),
        "aspect_ratio_p05": float(np.percentile(q, 5)) if len(q) else float("nan"),
        "aspect_ratio_min": float(q.min()) if len(q) else float("nan"),
        "frac_slivers": float((q < 0.1).mean()) if len(q) else float("nan"),  # r/R < 0.1: needle or cap
    }


P2S_THREADS = 2  # Warp CPU launches are single-threaded: queries are split over this many launch threads


@wp.kernel
def _closest_kernel(mesh: wp.uint64, points: wp.array(dtype=wp.vec3d), max_dist: float, offset: int,
                    out: wp.array(dtype=wp.float64)):
    tid = wp.tid() + offset
    p = points[tid]
    pf = wp.vec3(float(p[0]), float(p[1]), float(p[2]))
    q = wp.mesh_query_point_no_sign(mesh, pf, max_dist)
    if q.result:
        # the closest point from the float32 BVH, its distance recomputed in float64 from the barycentrics
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        d = wp.vec3d(p[0] - wp.float64(c[0]), p[1] - wp.float64(c[1]), p[2] - wp.float64(c[2]))
        out[tid] = wp.length(d)
    else:
        out[tid] = wp.float64(-1.0)


def point_to_surface(points: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(P,) float64 exact distance of each point to the nearest point of the triangles (V, F).

    Warp ``mesh_query_point_no_sign`` on a BVH of the mesh; coordinates are shifted to the mesh's bbox
    centre first so float32 keeps its precision far from the origin. Unsigned (open meshes are fine).
    """
    import threading

    points = np.asarray(points, np.float64)
    if len(points) == 0:
        return np.zeros(0)
    c = 0.5 * (V.min(0) + V.max(0))
    wp.init()
    mesh = wp.Mesh(wp.array((V - c).astype(np.float32), dtype=wp.vec3, device="cpu"),
                   wp.array(np.asarray(F, np.int32).reshape(-1), dtype=wp.int32, device="cpu"))
    pts = wp.array(points - c, dtype=wp.vec3d, device="cpu")
    out = wp.zeros(len(points), dtype=wp.float64, device="cpu")
    max_dist = float(4.0 * (np.linalg.norm(np.ptp(V, 0)) + np.abs(points - c).max()) + 1.0)
    bounds = np.linspace(0, len(points), P2S_THREADS + 1).astype(np.int64)

    def run(a, b):
        if b > a:
            wp.launch(_closest_kernel, dim=int(b - a), inputs=[mesh.id, pts, max_dist, int(a), out], device="cpu")

    ts = [threading.Thread(target=run, args=(bounds[i], bounds[i + 1])) for i in range(P2S_THREADS)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    wp.synchronize_device("cpu")
    d = out.numpy().copy()
    if np.any(d < 0):  # cannot happen with max_dist above the farthest possible distance
        raise RuntimeError(f"point_to_surface: {int((d < 0).sum())} queries found no triangle")
    return d


def _distance_stats(d_acc, d_comp, diag, tau_fractions, sfx: str) -> dict[str, float]:
    out = {
        f"accuracy{sfx}": float(d_acc.mean()), f"completeness{sfx}": float(d_comp.mean()),
        f"accuracy_median{sfx}": float(np.median(d_acc)), f"completeness_median{sfx}": float(np.median(d_comp)),
        f"chamfer_l1{sfx}": float(0.5 * (d_acc.mean() + d_comp.mean())),
        f"chamfer_sq_sum{sfx}": float((d_acc**2).mean() + (d_comp**2).mean()),
        f"hausdorff{sfx}": float(max(d_acc.max(), d_comp.max())),
    }
    out[f"chamfer_l1_rel{sfx}"] = out[f"chamfer_l1{sfx}"] / diag  # fraction of the reference bbox diagonal
    for frac in tau_fractions:
        tau = frac * diag
        prec, rec = float((d_acc < tau).mean()), float((d_comp < tau).mean())
        tag = _tag(frac)
        out[f"precision_{tag}{sfx}"] = prec
        out[f"recall_{tag}{sfx}"] = rec
        out[f"fscore_{tag}{sfx}"] = 0.0 if prec + rec == 0 else 2 * prec * rec / (prec + rec)
    return out


def compare(pred_V, pred_F, ref_V, ref_F, *, n_samples: int, seed: int, tau_fractions,
            point_to_surface_metrics: bool = True) -> dict[str, float]:
    """Distance metrics between two triangle surfaces from ``n_samples`` area-uniform samples each."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    p, pf = sample_surface(pred_V, pred_F, n_samples, rng)
    g, gf = sample_surface(ref_V, ref_F, n_samples, rng)
    pn, gn = face_normals(pred_V, pred_F)[pf], face_normals(ref_V, ref_F)[gf]
    d_acc, i_acc = cKDTree(g).query(p, workers=2)
    d_comp, i_comp = cKDTree(p).query(g, workers=2)
    diag = float(np.linalg.norm(ref_V.max(0) - ref_V.min(0)))
    out = {"bbox_diagonal": diag}
    out.update(_distance_stats(d_acc, d_comp, diag, tau_fractions, ""))
    nc_acc = np.abs((pn * gn[i_acc]).sum(1)).mean()
    nc_comp = np.abs((gn * pn[i_comp]).sum(1)).mean()
    out["normal_consistency"] = float(0.5 * (nc_acc + nc_comp))
    if point_to_surface_metrics:
        # the same samples, each to the other mesh's triangles: exact, no sampling floor
        out.update(_distance_stats(point_to_surface(p, ref_V, ref_F), point_to_surface(g, pred_V, pred_F),
                                   diag, tau_fractions, "_p2s"))
    return out


@node("evaluate.mesh", version="2", requires=("pymeshlab", "scipy", "warp-lang"), resources={"pymeshlab": 1})
def evaluate_mesh(
    pred: Mesh,
    reference: Mesh,
    *,
    n_samples: Annotated[int, Field(gt=0, le=10_000_000, description="samples drawn on each surface")] = 200_000,
    seed: int = 0,
    tau_fractions: Annotated[list[float], Field(min_length=1, description="F-score thresholds as fractions of the reference bbox diagonal")] = [0.01, 0.005],  # noqa: B006
    quality: bool = True,
) -> Metrics:
    """Score a mesh against a reference (e.g. the tessellated CAD): Chamfer (DTU ½(acc+comp) and the seed's
    squared sum), accuracy, completeness, F-score at τ, normal consistency, topology and triangle quality.
    Every distance metric comes twice: sample-to-sample (no suffix) and sample-to-triangles (``_p2s``, exact).

    Both meshes must share units; distances are in those units, ``*_rel`` values are fractions of the
    reference bbox diagonal. See the module docstring for the exact definitions.
    """
    problems = []
    for name, m in (("pred", pred), ("reference", reference)):
        if len(m.faces) == 0:
            problems.append(f"'{name}' mesh has no faces")
        else:
            tri = m.vertices[m.faces]
            area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
            if not area > _AREA_EPS:
                problems.append(f"'{name}' mesh has zero surface area")
    if pred.units != reference.units:
        problems.append(f"units differ: pred is in {pred.units!r}, reference in {reference.units!r} (convert one first)")
    for f in tau_fractions:
        if not 0 < f < 1:
            problems.append(f"tau_fractions entries must lie in (0, 1), got {f}")
    if problems:
        raise InputError("evaluate.mesh: " + "; ".join(problems))
    vals = compare(pred.vertices, pred.faces, reference.vertices, reference.faces,
                   n_samples=n_samples, seed=seed, tau_fractions=tau_fractions)
    vals.update(topology(pred.vertices, pred.faces))
    if quality:
        vals.update(triangle_quality(pred.vertices, pred.faces))
    vals["n_vertices"] = len(pred.vertices)
    vals["n_faces"] = len(pred.faces)
    return Metrics(vals, provenance={"op": "evaluate.mesh", "n_samples": n_samples, "seed": seed,
                                     "tau_fractions": list(tau_fractions), "units": pred.units,
                                     "distance": "point-to-point between area-uniform samples (no suffix); "
                                                 "samples to the other mesh's triangles (suffix _p2s)"})


TABLE_COLUMNS = ["chamfer_l1", "chamfer_l1_rel", "chamfer_l1_p2s", "chamfer_l1_rel_p2s", "chamfer_sq_sum",
                 "accuracy", "completeness", "fscore_1pct", "fscore_0p5pct", "fscore_1pct_p2s", "fscore_0p5pct_p2s", "normal_consistency", "watertight", "manifold", "components", "genus", "n_faces",
                 "aspect_ratio_mean", "edge_ratio_p95"]


@node("evaluate.mesh_table", version="1")
def mesh_table(
    m0: Metrics | None = None, m1: Metrics | None = None, m2: Metrics | None = None, m3: Metrics | None = None,
    m4: Metrics | None = None, m5: Metrics | None = None, m6: Metrics | None = None, m7: Metrics | None = None,
    *,
    labels: Annotated[list[str], Field(min_length=1, max_length=8, description="row names, one per connected input m0, m1, ... in order")],
    columns: Annotated[list[str], Field(min_length=1, description="metric names to tabulate")] = TABLE_COLUMNS,  # noqa: B006
) -> Metrics:
    """One row per method: collects evaluate.mesh results into ``tables["methods"]`` (and flat
    ``<label>.<metric>`` values, so sweeps can plot them)."""
    given = [m for m in (m0, m1, m2, m3, m4, m5, m6, m7) if m is not None]
    if len(given) != len(labels):
        raise InputError(f"evaluate.mesh_table: {len(given)} metrics inputs but {len(labels)} labels {labels}; "
                         "connect m0, m1, ... in the order of the labels")
    if len(set(labels)) != len(labels):
        raise InputError(f"evaluate.mesh_table: labels must be unique, got {labels}")
    rows, flat = [], {}
    for label, m in zip(labels, given):
        row = {"method": label}
        for c in columns:
            v = m.values.get(c, float("nan"))
            row[c] = v
            flat[f"{label}.{c}"] = v
        rows.append(row)
    return Metrics(flat, provenance={"op": "evaluate.mesh_table", "labels": labels}, tables={"methods": rows})
