"""Points on triangles: face geometry, barycentric sampling, count allocation and sample attributes.

The samplers in this package differ only in *where* they put points; this module turns (face, barycentric)
pairs into a ``SurfaceSamples`` with normals, part ids, colours and local spacing, the same way for all.
Colours come from the mesh's texture (UVs interpolated at the barycentrics, prefiltered at the sample
spacing), else its vertex or part colours: nodes/mesh/texture.py.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from splatbridge import InputError
from splatbridge.artifacts import Mesh, SurfaceSamples

# faces thinner than this (relative to the squared bbox diagonal) have no usable normal
DEGENERATE_AREA_REL = 1e-14
# neighbours used for the k-NN density estimate behind ``spacing`` (k = 10 keeps its std. error ≈ 16 %)
SPACING_K = 10
# area of one hexagonal-lattice cell of spacing h is (√3/2)·h²; spacing = sqrt(2 / (√3 · density))
HEX_CELL = np.sqrt(3.0) / 2.0


def face_geometry(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals and areas.

    Returns normals : (F, 3) float64 (zero rows for degenerate faces), areas : (F,) float64.
    """
    tri = mesh.vertices[mesh.faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    dbl = np.linalg.norm(cross, axis=1)
    normals = np.zeros_like(cross)
    ok = dbl > 0
    normals[ok] = cross[ok] / dbl[ok, None]
    return normals, 0.5 * dbl


def check_mesh(mesh: Mesh, op: str) -> tuple[np.ndarray, np.ndarray]:
    """Face normals and areas, after checking that the mesh has surface to sample."""
    if not isinstance(mesh, Mesh):
        raise InputError(f"{op}: expected a Mesh input, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise InputError(f"{op}: mesh has no faces ({mesh.summary()})")
    normals, areas = face_geometry(mesh)
    diag2 = float(np.sum(np.ptp(mesh.vertices, axis=0) ** 2))
    if areas.sum() <= DEGENERATE_AREA_REL * max(diag2, 1e-300):
        raise InputError(f"{op}: mesh has zero total area ({mesh.summary()})")
    return normals, areas


def allocate(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Integer counts summing to ``n``, proportional to ``weights`` (systematic sampling, low variance).

    Each entry gets floor or ceil of its expected count; which ones round up is decided by one
    random offset, so the allocation is unbiased and deterministic given the generator.
    """
    w = np.asarray(weights, np.float64)
    total = w.sum()
    if n <= 0 or total <= 0:
        return np.zeros(len(w), np.int64)
    cum = np.concatenate([[0.0], np.cumsum(w) / total * n])
    cum[-1] = n
    ticks = rng.random() + np.arange(n)
    return np.diff(np.searchsorted(ticks, cum, side="left")).astype(np.int64)


def uniform_barycentric(count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) float64 barycentric coordinates uniform over a triangle (square-root warp)."""
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    return np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)


def sample_faces(mesh: Mesh, counts: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``counts[f]`` uniform points on each face f. Returns face ids (M,) int64 and barycentrics (M, 3)."""
    face_ids = np.repeat(np.arange(len(mesh.faces)), counts)
    return face_ids, uniform_barycentric(len(face_ids), rng)


def points_from_barycentric(mesh: Mesh, face_ids: np.ndarray, bary: np.ndarray) -> np.ndarray:
    tri = mesh.vertices[mesh.faces[face_ids]]
    return np.einsum("ni,nij->nj", bary, tri)


def face_colors(mesh: Mesh, face_ids: np.ndarray, bary: np.ndarray,
                spacing: np.ndarray | None = None) -> np.ndarray | None:
    """(M, 3) float32 colours in [0, 1]: the base-colour texture (read at the mip level of ``spacing``,
    world units) × part colour on textured parts, else vertex colours interpolated, else the part colour,
    else None. See nodes/mesh/texture.py."""
    from splatbridge.nodes.mesh.texture import surface_colors

    return surface_colors(mesh, face_ids, bary, spacing)


def local_spacing(points: np.ndarray, part_id: np.ndarray, k: int = SPACING_K) -> np.ndarray:
    """Local sample spacing per point, from a k-NN density estimate within its part.

    density ρ = (k - 1) / (π d_k²) (d_k: distance to the k-th neighbour, unbiased for uniform points);
    spacing = sqrt(2 / (√3 ρ)), the edge length of the hexagonal lattice with that density, so a perfect
    lattice of spacing h reports h. Parts with fewer than 2 points get the bbox-diagonal of all points.

    points : (N, 3) float64; part_id : (N,) int. Returns (N,) float64, scene units.
    """
    out = np.zeros(len(points), np.float64)
    if len(points) == 0:
        return out
    fallback = float(np.linalg.norm(np.ptp(points, axis=0))) or 1.0
    for p in np.unique(part_id):
        idx = np.flatnonzero(part_id == p)
        if len(idx) < 2:
            out[idx] = fallback
            continue
        kk = min(k, len(idx) - 1)
        d, _ = cKDTree(points[idx], balanced_tree=False, compact_nodes=False).query(points[idx], k=kk + 1, workers=-1)
        dk = d[:, -1]
        dens = max(kk - 1, 1) / (np.pi * np.maximum(dk, 1e-300) ** 2)
        out[idx] = np.sqrt(1.0 / (HEX_CELL * dens))
    return out


def spacing_from_density(density: np.ndarray) -> np.ndarray:
    """Hexagonal-lattice spacing √(2 / (√3 ρ)) for a known sample density ρ (samples per unit area)."""
    return np.sqrt(1.0 / (HEX_CELL * np.maximum(density, 1e-300)))


def make_samples(mesh: Mesh, face_ids: np.ndarray, bary: np.ndarray, face_normals: np.ndarray,
                 points: np.ndarray | None = None, normals: np.ndarray | None = None,
                 spacing: np.ndarray | None = None) -> SurfaceSamples:
    """Assemble SurfaceSamples from (face, barycentric) pairs; normals default to the face normals."""
    face_ids = np.asarray(face_ids, np.int64)
    if points is None:
        points = points_from_barycentric(mesh, face_ids, bary)
    if normals is None:
        normals = face_normals[face_ids]
    part = mesh.face_part[face_ids]
    if spacing is None:
        spacing = local_spacing(points, part)
    return SurfaceSamples(points, normals, part, face_ids.astype(np.int32), spacing,
                          face_colors(mesh, face_ids, bary, spacing), list(mesh.part_names), mesh.units, mesh.frame)


def drop_degenerate(counts: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """Zero the counts of zero-area faces (they have no normal); their weight is zero anyway."""
    counts = counts.copy()
    counts[areas <= 0] = 0
    return counts
