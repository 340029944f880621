"""Point preparation for shape fitting: mesh -> oriented samples, statistical outlier removal, voxel downsampling."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from splatbridge import InputError, node
from splatbridge.artifacts import Gaussians, Mesh, SurfaceSamples


def _subset(s: SurfaceSamples, idx: np.ndarray, points=None, normals=None) -> SurfaceSamples:
    return SurfaceSamples(s.points[idx] if points is None else points, s.normals[idx] if normals is None else normals,
                          s.part_id[idx], s.face_id[idx], s.spacing[idx],
                          None if s.colors is None else s.colors[idx], list(s.part_names), s.units, s.frame)


# curvature-adaptive density: a triangle of curvature κ gets (samples_per_radian · κ · s0)² times the
# area-uniform density (s0 = area-uniform spacing), so a small hole gets enough samples around its
# circumference to be found; never more than this many times the flat density
MAX_DENSITY_RATIO = 16.0
_SHARP_RAD = 0.5  # neighbouring triangles bent more than this (≈ 29°) meet at a sharp edge, not a curve


def triangle_curvature(V: np.ndarray, F: np.ndarray, tri_normals: np.ndarray) -> np.ndarray:
    """(F,) curvature estimate per triangle, 1/scene units: the largest (angle between normals / distance
    between centroids) over the triangle's edge neighbours, sharp edges (> 0.5 rad) excluded."""
    import trimesh

    tm = trimesh.Trimesh(V, F, process=False, validate=False)
    adj = tm.face_adjacency
    kappa = np.zeros(len(F))
    if len(adj) == 0:
        return kappa
    c = V[F].mean(1)
    cosang = np.clip(np.abs((tri_normals[adj[:, 0]] * tri_normals[adj[:, 1]]).sum(1)), 0, 1)
    ang = np.arccos(cosang)
    dist = np.linalg.norm(c[adj[:, 0]] - c[adj[:, 1]], axis=1)
    k = np.where((ang < _SHARP_RAD) & (dist > 0), ang / np.maximum(dist, 1e-300), 0.0)
    np.maximum.at(kappa, adj[:, 0], k)
    np.maximum.at(kappa, adj[:, 1], k)
    return kappa


@node("reverse.mesh_samples", version="2")
def mesh_samples(mesh: Mesh, *, n: Annotated[int, Field(gt=0, description="number of samples")] = 20000,
                 samples_per_radian: Annotated[float, Field(ge=0, le=100, description="curvature-adaptive density: curved triangles get at least this many samples per radian of turn (up to 16x the flat density); 0: area-uniform")] = 2.0,
                 seed: int = 0) -> SurfaceSamples:
    """Oriented samples of a mesh for shape fitting, denser where the surface is curved.

    Area-uniform on flat regions; a triangle of curvature κ gets max(1, (samples_per_radian·κ·s0)²) times
    that density (≤ 16×, s0 = the area-uniform spacing), so holes of a few mm on a 200 mm block keep
    enough samples to be detected at any min_points. ``spacing`` = each sample's local spacing. Normals
    are the triangle normals: interpolated vertex normals are wrong wherever a tessellation welds
    vertices across a sharp edge (a cone's base disk would get tilted normals); face_id = mesh face.
    """
    F, V = mesh.faces, mesh.vertices
    if len(F) == 0:
        raise InputError("reverse.mesh_samples: the mesh has no faces")
    tri = V[F]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    if area.sum() <= 0:
        raise InputError("reverse.mesh_samples: the mesh has zero surface area")
    nrm_f = cr / np.maximum(np.linalg.norm(cr, axis=1, keepdims=True), 1e-300)
    dens = np.ones(len(F))
    if samples_per_radian > 0:
        s0 = np.sqrt(area.sum() / n)
        kappa = triangle_curvature(V, F, nrm_f)
        dens = np.clip((samples_per_radian * kappa * s0) ** 2, 1.0, MAX_DENSITY_RATIO)
    w = area * dens
    rng = np.random.default_rng(seed)
    fid = rng.choice(len(F), n, p=w / w.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    b = np.c_[1 - u - v, u, v]
    pts = (tri[fid] * b[:, :, None]).sum(1)
    spacing = np.sqrt(w.sum() / n / dens[fid])
    return SurfaceSamples(pts, nrm_f[fid], mesh.face_part[fid], fid.astype(np.int32), spacing, None,
                          list(mesh.part_names), mesh.units, mesh.frame)


@node("reverse.prefilter", version="1")
def prefilter(
    samples: SurfaceSamples,
    *,
    k: Annotated[int, Field(gt=0, le=200, description="neighbours for the statistical outlier test")] = 16,
    std_ratio: Annotated[float, Field(gt=0, description="drop points whose mean k-NN distance exceeds mean + std_ratio·std")] = 2.0,
    voxel: Annotated[float | None, Field(ge=0, description="voxel size for downsampling, scene units; 0/None: no downsampling")] = None,
) -> SurfaceSamples:
    """Statistical outlier removal then voxel downsampling (one representative sample per voxel).

    The outlier test is Open3D's/PCL's: mean distance to the k nearest neighbours against the global mean
    + ``std_ratio`` standard deviations. Downsampling keeps, per occupied voxel, the sample closest to the
    voxel's centroid (so points stay on the surface and keep their own normal and ids).
    """
    n = len(samples)
    if n <= k:
        raise InputError(f"reverse.prefilter: needs more than k={k} samples, got {n}")
    P = samples.points
    d, _ = cKDTree(P).query(P, k + 1)
    md = d[:, 1:].mean(1)
    keep = np.flatnonzero(md <= md.mean() + std_ratio * md.std())
    if voxel:
        Q = P[keep]
        ijk = np.floor((Q - Q.min(0)) / voxel).astype(np.int64)
        _, inv, cnt = np.unique(ijk, axis=0, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        cen = np.zeros((len(cnt), 3))
        np.add.at(cen, inv, Q)
        cen /= cnt[:, None]
        dist = np.linalg.norm(Q - cen[inv], axis=1)
        order = np.lexsort((dist, inv))  # per voxel, the closest sample first
        first = order[np.r_[True, inv[order][1:] != inv[order][:-1]]]
        keep = keep[np.sort(first)]
    if len(keep) == 0:
        raise InputError("reverse.prefilter: every sample was removed; raise std_ratio or lower voxel")
    return _subset(samples, keep)


@node("reverse.gaussian_samples", version="1")
def gaussian_samples(gaussians: Gaussians, reference: Mesh | None = None, *,
                     min_opacity: Annotated[float, Field(ge=0, lt=1, description="drop Gaussians less opaque than this")] = 0.0) -> SurfaceSamples:
    """Oriented points from Gaussians (BrepGaussian-like fitting): centre = point, shortest axis = normal.

    With a ``reference`` mesh each point gets the face id of its closest reference triangle (for
    evaluate.primitives) and its normal is flipped to agree with that face; without one the normal
    sign is the Gaussian's own (RANSAC uses |cos|, so the sign does not matter for fitting).
    """
    from scipy.spatial.transform import Rotation

    if len(gaussians.means) == 0:
        raise InputError("reverse.gaussian_samples: the Gaussians are empty")
    keep = np.flatnonzero(1 / (1 + np.exp(-gaussians.logit_opacities.astype(np.float64))) >= min_opacity)
    if len(keep) == 0:
        raise InputError(f"reverse.gaussian_samples: no Gaussian has opacity >= {min_opacity}")
    q = gaussians.quats[keep].astype(np.float64)
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # wxyz -> scipy's xyzw
    axis = np.argmin(gaussians.log_scales[keep], axis=1)
    nrm = R[np.arange(len(keep)), :, axis]
    pts = gaussians.means[keep].astype(np.float64)
    face = np.full(len(keep), -1, np.int32)
    if reference is not None and len(reference.faces):
        import trimesh

        tm = trimesh.Trimesh(reference.vertices, reference.faces, process=False)
        _, _, tri = trimesh.proximity.closest_point(tm, pts)
        face = tri.astype(np.int32)
        flip = (nrm * tm.face_normals[tri]).sum(1) < 0
        nrm[flip] *= -1
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return SurfaceSamples(pts, nrm, gaussians.part_id[keep] if gaussians.part_id is not None else None, face,
                          None, None, list(gaussians.part_names), gaussians.units, gaussians.frame)
