"""Texture lookup: the one place that turns (face, barycentric) points of a Mesh into albedo colours.

UVs are the Mesh's OpenGL / OBJ convention (u right, v up, (0, 0) = bottom-left of the image); texel
centres sit at ((i + 0.5) / W, 1 - (j + 0.5) / H) for column i and row j; wrapping repeats (the glTF
default sampler). Lookups are bilinear on a mip pyramid (2×2 box filter, odd sizes keep their last
row / column, so non-power-of-two images work) with trilinear blending between the two levels whose
texel size brackets the footprint of one sample or pixel, so colours are prefiltered at the sampling
rate and do not alias. Samplers (``nodes/sample``), ``gaussians.from_mesh_faces`` and the mesh renderer's
pyramid all come from here.
"""

from __future__ import annotations

import numpy as np

from splatbridge import InputError
from splatbridge.artifacts import Mesh

# the footprint of one sample is its spacing (the side of the area it stands for), in world units
MIN_FOOTPRINT_TEXELS = 1.0  # below one texel, level 0 (bilinear magnification)


def mip_pyramid(image: np.ndarray) -> list[np.ndarray]:
    """[(H_l, W_l, C) float32 in [0, 1]] from level 0 (the image) down to 1×1, each level a 2×2 box
    average of the previous one (an odd last row / column is averaged with itself)."""
    img = np.asarray(image)
    scale = 65535.0 if img.dtype == np.uint16 else 255.0 if img.dtype.kind in "ui" else 1.0
    level = img.astype(np.float32) / np.float32(scale)
    if level.ndim == 2:
        level = level[:, :, None]
    levels = [level]
    while level.shape[0] > 1 or level.shape[1] > 1:
        h, w = level.shape[:2]
        if h % 2 and h > 1:
            level = np.concatenate([level, level[-1:]], 0)
        if w % 2 and w > 1:
            level = np.concatenate([level, level[:, -1:]], 1)
        h2, w2 = max(h // 2 + h % 2, 1) if h > 1 else 1, max(w // 2 + w % 2, 1) if w > 1 else 1
        fy, fx = (2 if h > 1 else 1), (2 if w > 1 else 1)
        level = level.reshape(h2, fy, w2, fx, -1).mean(axis=(1, 3), dtype=np.float32)
        levels.append(level)
    return levels


def bilinear(image: np.ndarray, uvs: np.ndarray) -> np.ndarray:
    """Bilinear lookup with repeat wrapping. image : (H, W, C) float; uvs : (N, 2) OpenGL convention.
    Returns (N, C) float32."""
    H, W = image.shape[:2]
    u = np.asarray(uvs[:, 0], np.float64)
    v = np.asarray(uvs[:, 1], np.float64)
    x = u * W - 0.5
    y = (1.0 - v) * H - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    ax, ay = (x - x0)[:, None], (y - y0)[:, None]
    x0 = x0.astype(np.int64) % W
    y0 = y0.astype(np.int64) % H
    x1, y1 = (x0 + 1) % W, (y0 + 1) % H
    top = image[y0, x0] * (1 - ax) + image[y0, x1] * ax
    bot = image[y1, x0] * (1 - ax) + image[y1, x1] * ax
    return (top * (1 - ay) + bot * ay).astype(np.float32)


def trilinear(levels: list[np.ndarray], uvs: np.ndarray, footprint_texels: np.ndarray) -> np.ndarray:
    """Lookup at the mip level log2(footprint) (texels of level 0), blending the two nearest levels.
    Returns (N, C) float32."""
    lod = np.log2(np.maximum(np.asarray(footprint_texels, np.float64), MIN_FOOTPRINT_TEXELS))
    lod = np.clip(lod, 0.0, len(levels) - 1)
    lo = np.floor(lod).astype(np.int64)
    frac = (lod - lo)[:, None].astype(np.float32)
    out = np.zeros((len(uvs), levels[0].shape[2]), np.float32)
    for level in np.unique(lo):
        m = lo == level
        a = bilinear(levels[level], uvs[m])
        b = bilinear(levels[min(level + 1, len(levels) - 1)], uvs[m])
        out[m] = a * (1 - frac[m]) + b * frac[m]
    return out


def texels_per_unit(mesh: Mesh, face_ids: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(M,) level-0 texels per world unit on each face: sqrt(UV area in texels / world area)."""
    f = mesh.faces[face_ids]
    uv = mesh.vertex_uvs[f].astype(np.float64) * np.array([size[1], size[0]], np.float64)  # texel units
    duv1, duv2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    a_uv = 0.5 * np.abs(duv1[:, 0] * duv2[:, 1] - duv1[:, 1] * duv2[:, 0])
    tri = mesh.vertices[f]
    a_w = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return np.sqrt(a_uv / np.maximum(a_w, 1e-300))


def _part_rgb(mesh: Mesh) -> np.ndarray | None:
    if not mesh.part_colors:
        return None
    pc = np.asarray(mesh.part_colors, np.float64)
    if pc.ndim != 2 or pc.shape[1] < 3 or len(pc) < len(mesh.part_names):
        raise InputError(f"Mesh: part_colors must be one RGB per part ({len(mesh.part_names)} parts), got shape {pc.shape}")
    return pc[:, :3]


def surface_colors(mesh: Mesh, face_ids: np.ndarray, bary: np.ndarray, spacing: np.ndarray | None = None,
                   pyramids: dict | None = None) -> np.ndarray | None:
    """(M, 3) float32 albedo in [0, 1] at (face, barycentric) points, or None when the mesh has no colour.

    Textured parts: base-colour texture at the interpolated UV × the part colour (baseColorFactor), read
    trilinearly at the mip level of ``spacing`` (M,) world units (None: level 0, bilinear). Other faces:
    interpolated vertex colours, else the part colour. ``pyramids`` caches mip pyramids by texture index.
    """
    face_ids = np.asarray(face_ids, np.int64)
    bary = np.asarray(bary, np.float64)
    pc = _part_rgb(mesh)
    if mesh.vertex_colors is not None:
        vc = mesh.vertex_colors[:, :3].astype(np.float64) / 255.0
        out = np.einsum("ni,nij->nj", bary, vc[mesh.faces[face_ids]])
    elif pc is not None:
        out = pc[mesh.face_part[face_ids]].copy()
    elif not mesh.textured:
        return None
    else:
        out = np.full((len(face_ids), 3), 0.7)
    if mesh.textured:
        pyramids = {} if pyramids is None else pyramids
        ftex = np.asarray(mesh.part_textures, np.int64)[mesh.face_part[face_ids]]
        for t in np.unique(ftex[ftex >= 0]):
            m = np.flatnonzero(ftex == t)
            if t not in pyramids:
                pyramids[t] = mip_pyramid(mesh.textures[t])
            levels = pyramids[t]
            uv = np.einsum("ni,nij->nj", bary[m], mesh.vertex_uvs[mesh.faces[face_ids[m]]].astype(np.float64))
            if spacing is None:
                rgb = bilinear(levels[0], uv)[:, :3]
            else:
                foot = np.asarray(spacing, np.float64)[m] * texels_per_unit(mesh, face_ids[m], levels[0].shape[:2])
                rgb = trilinear(levels, uv, foot)[:, :3]
            factor = pc[mesh.face_part[face_ids[m]]] if pc is not None else 1.0
            out[m] = rgb * factor
    return np.clip(out, 0.0, 1.0).astype(np.float32)


__all__ = ["mip_pyramid", "bilinear", "trilinear", "texels_per_unit", "surface_colors"]
