"""Gaussian initialisation from a surface: one flat Gaussian per sample, face or vertex.

Each Gaussian sits on the surface with rotation columns [t1, t2, n] (its third axis is the surface
normal), tangent standard deviations from the local sample spacing (or the seed's √A/2 rule), a thin
standard deviation along the normal, an opacity given as a probability (stored as a logit), SH DC from
the sample colour and zero higher bands, and the part id of the sample.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, node
from splatbridge.artifacts import SH_C0, Gaussians, Mesh, SurfaceSamples, sh_coeffs_for_degree

from .frames import matrices_to_quats, tangent_frames

# σ_t = SPACING_FACTOR · spacing. On a hexagonal lattice of spacing h the farthest surface point (a
# triangle centre) is h/√3 from three samples; with σ = 0.7 h each gives exp(-(1/3)/(2·0.49)) ≈ 0.71 of
# its opacity there, so three splats at opacity 0.9 leave a transmittance < 0.03. Poisson-disk sets are
# less regular than a lattice: measured on a plate, 0.6 leaves ~1 % of points below α 0.95 at opacity
# 0.99, 0.7 none (tests/nodes/gaussians/test_gaussians_init.py), so 0.7 is the smallest safe factor.
SPACING_FACTOR = 0.7
# the normal axis is this fraction of the tangent σ in "spacing" mode (a surfel, not a ball)
NORMAL_RATIO = 0.1
# the seed's absolute normal σ (DESIGN §9), scene units, in "seed" mode
SEED_NORMAL_SCALE = 0.01
# hexagonal-lattice cell area per sample of spacing h: A = (√3/2)·h²
HEX_CELL = np.sqrt(3.0) / 2.0

Probability = Annotated[float, Field(gt=0, lt=1, description="initial opacity (probability), stored as logit")]
SHDegree = Annotated[int, Field(ge=0, le=3, description="SH degree of the output; bands above 0 are zero")]
_Unit = Annotated[float, Field(ge=0, le=1)]
RGB = tuple[_Unit, _Unit, _Unit]


def logit(p: float) -> float:
    return float(np.log(p / (1.0 - p)))


def sh_from_colors(colors: np.ndarray, degree: int) -> np.ndarray:
    """(N, 3) rgb in [0, 1] -> (N, K, 3) float32 SH with DC = (rgb - 0.5) / C0 and zero higher bands."""
    sh = np.zeros((len(colors), sh_coeffs_for_degree(degree), 3), np.float32)
    sh[:, 0] = (np.asarray(colors, np.float64) - 0.5) / SH_C0
    return sh


def _colors(samples: SurfaceSamples, default_color) -> np.ndarray:
    if samples.colors is not None:
        return np.clip(samples.colors.astype(np.float64), 0.0, 1.0)
    return np.broadcast_to(np.asarray(default_color, np.float64), (len(samples), 3))


def gaussians_from_frames(means, frames, sigmas, colors, part_id, *, opacity: float, sh_degree: int,
                          part_names, units: str, frame: str) -> Gaussians:
    """Assemble Gaussians from (N, 3) means, (N, 3, 3) frames, (N, 3) standard deviations, (N, 3) rgb."""
    sigmas = np.asarray(sigmas, np.float64)
    if np.any(~(sigmas > 0)):
        bad = int((~(sigmas > 0)).any(axis=1).sum())
        raise InputError(f"gaussians: {bad} Gaussian(s) would get a non-positive scale (zero spacing or area)")
    return Gaussians(means, np.log(sigmas), matrices_to_quats(frames), np.full(len(means), logit(opacity)),
                     sh_from_colors(colors, sh_degree), part_id, list(part_names), units=units, frame=frame)


def from_samples_fn(samples: SurfaceSamples, *, scale_mode: str = "spacing", spacing_factor: float = SPACING_FACTOR,
                    normal_scale: float | None = None, opacity: float = 0.9, sh_degree: int = 3,
                    default_color=(0.5, 0.5, 0.5)) -> Gaussians:
    """Plain-function form of ``gaussians.from_samples`` (same arguments)."""
    if not isinstance(samples, SurfaceSamples):
        raise InputError(f"gaussians.from_samples: expected SurfaceSamples, got {type(samples).__name__}")
    if len(samples) == 0:
        raise InputError("gaussians.from_samples: no samples")
    spacing = samples.spacing
    if np.any(~(spacing > 0)):
        raise InputError(f"gaussians.from_samples: {int((~(spacing > 0)).sum())} sample(s) have spacing <= 0; "
                         "the sampler must fill SurfaceSamples.spacing")
    if scale_mode == "spacing":
        sig_t = spacing_factor * spacing
        sig_n = NORMAL_RATIO * sig_t if normal_scale is None else np.full(len(spacing), normal_scale)
    elif scale_mode == "seed":
        sig_t = 0.5 * np.sqrt(HEX_CELL * spacing ** 2)  # √A/2 with A the area one sample represents
        sig_n = np.full(len(spacing), SEED_NORMAL_SCALE if normal_scale is None else normal_scale)
    else:
        raise InputError(f"gaussians.from_samples: scale_mode must be 'spacing' or 'seed', got {scale_mode!r}")
    frames = tangent_frames(samples.normals)
    sigmas = np.stack([sig_t, sig_t, sig_n], 1)
    return gaussians_from_frames(samples.points, frames, sigmas, _colors(samples, default_color), samples.part_id,
                                 opacity=opacity, sh_degree=sh_degree, part_names=samples.part_names,
                                 units=samples.units, frame=samples.frame)


@node("gaussians.from_samples", version="1")
def from_samples(
    samples: SurfaceSamples,
    *,
    scale_mode: Annotated[Literal["spacing", "seed"], Field(description="tangent σ from local spacing (spacing) "
                                                                         "or the seed rule √A/2 (seed)")] = "spacing",
    spacing_factor: Annotated[float, Field(gt=0, le=10, description="σ_t = factor · spacing (spacing mode)")] = SPACING_FACTOR,
    normal_scale: Annotated[float | None, Field(gt=0, description="σ along the normal, scene units; None = "
                                                                  "0.1·σ_t (spacing) or 0.01 (seed)")] = None,
    opacity: Probability = 0.9,
    sh_degree: SHDegree = 3,
    default_color: Annotated[RGB, Field(description="rgb in [0, 1] where samples have no colour")] = (0.5, 0.5, 0.5),
) -> Gaussians:
    """One flat Gaussian per sample: mean = point, rotation [t1, t2, n], scales from spacing, SH DC from colour.

    spacing mode: σ = [f·s, f·s, σ_n] with s the sample's local spacing, so neighbours overlap enough to
    cover the surface. seed mode: σ = [√A/2, √A/2, 0.01] with A = (√3/2)·s², the area per sample.
    """
    return from_samples_fn(samples, scale_mode=scale_mode, spacing_factor=spacing_factor, normal_scale=normal_scale,
                           opacity=opacity, sh_degree=sh_degree, default_color=default_color)


@node("gaussians.from_mesh_faces", version="2")
def from_mesh_faces(
    mesh: Mesh,
    *,
    normal_scale: Annotated[float, Field(gt=0, description="σ along the normal, scene units")] = SEED_NORMAL_SCALE,
    opacity: Probability = 0.9,
    sh_degree: SHDegree = 3,
    default_color: Annotated[RGB, Field(description="rgb in [0, 1] where the mesh has no colour")] = (0.5, 0.5, 0.5),
) -> Gaussians:
    """One Gaussian per non-degenerate face (seed §1.4): centroid, frame [edge01, n × edge01, n], σ = [√A/2, √A/2, σ_n].

    Colour: the base-colour texture at the centroid's UV, averaged over the face (mip level of √A) × the
    part colour, else the mean of the face's vertex colours, else its part colour, else ``default_color``.
    SH DC from that colour, higher bands zero.
    """
    from splatbridge.nodes.sample.surface import check_mesh, face_colors

    fn, areas = check_mesh(mesh, "gaussians.from_mesh_faces")
    ok = np.flatnonzero(areas > 0)
    tri = mesh.vertices[mesh.faces[ok]]
    frames = tangent_frames(fn[ok], tri[:, 1] - tri[:, 0])
    sig_t = 0.5 * np.sqrt(areas[ok])
    sigmas = np.stack([sig_t, sig_t, np.full(len(ok), normal_scale)], 1)
    # the face's colour prefiltered over the face: mip level of the side √A of the face
    col = face_colors(mesh, ok, np.full((len(ok), 3), 1.0 / 3.0), np.sqrt(areas[ok]))
    col = np.broadcast_to(np.asarray(default_color, np.float64), (len(ok), 3)) if col is None else col
    return gaussians_from_frames(tri.mean(axis=1), frames, sigmas, col, mesh.face_part[ok], opacity=opacity,
                                 sh_degree=sh_degree, part_names=mesh.part_names, units=mesh.units, frame=mesh.frame)


@node("gaussians.from_vertices", version="1")
def from_vertices(
    mesh: Mesh,
    *,
    spacing_factor: Annotated[float, Field(gt=0, le=10, description="σ_t = factor · local vertex spacing")] = SPACING_FACTOR,
    normal_scale: Annotated[float | None, Field(gt=0, description="σ along the normal; None = 0.1·σ_t")] = None,
    opacity: Probability = 0.9,
    sh_degree: SHDegree = 3,
    default_color: Annotated[RGB, Field(description="rgb in [0, 1] where the mesh has no colour")] = (0.5, 0.5, 0.5),
) -> Gaussians:
    """One Gaussian per (vertex, part): sample.vertex followed by gaussians.from_samples in spacing mode."""
    from splatbridge.nodes.sample.basic import vertex

    return from_samples_fn(vertex(mesh), scale_mode="spacing", spacing_factor=spacing_factor,
                           normal_scale=normal_scale, opacity=opacity, sh_degree=sh_degree, default_color=default_color)
