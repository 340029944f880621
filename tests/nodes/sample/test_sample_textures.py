"""Samples carry the texture's colour (issue 23): every sampler interpolates UVs at its barycentrics and
reads the texture bilinearly, prefiltered at the sample spacing; the Gaussians take that colour as SH DC."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from splatbridge.artifacts import SH_C0
from splatbridge.nodes.gaussians.initialize import from_mesh_faces, from_samples
from splatbridge.nodes.mesh.texture import bilinear, mip_pyramid
from splatbridge.nodes.sample import area_weighted, curvature_sample, edge_aware, face, poisson_disk, vertex

_spec = importlib.util.spec_from_file_location("texkit", Path(__file__).parents[1] / "mesh" / "texkit.py")
texkit = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(texkit)

SIZE = 10.0
# samples ~1-2 texels apart read mip levels 0-1: 8-bit quantisation (1/510) + linear-interpolation error over
# a level-1 texel (|f''| h² / 8 with h = 2/48: 0.4·(2π)²·(2/48)²/8 ≈ 3.4e-3) + its box filter (≈ 1e-3)
PREFILTERED_ATOL = 0.012

SAMPLERS = {
    "vertex": lambda m: vertex(m),
    "face": lambda m: face(m, per_face=1),
    "area_weighted": lambda m: area_weighted(m, n=3000),
    "poisson_disk": lambda m: poisson_disk(m, n=3000),
    "curvature": lambda m: curvature_sample(m, n=3000),
    "edge_aware": lambda m: edge_aware(m, n=3000),
}


@pytest.mark.parametrize("name", list(SAMPLERS))
def test_every_sampler_reads_the_texture_at_its_points(name):
    """Colour at each sample = the analytic function the texture was made from, at uv = xy / size, × factor."""
    tex, f = texkit.smooth_texture()
    factor = np.array([1.0, 0.8, 0.6])
    m = texkit.textured_plane(tex, n=40, size=SIZE, factor=factor)
    s = SAMPLERS[name](m)
    assert s.colors is not None and len(s) > 1000
    assert np.median(s.spacing) * 48 / SIZE < 2.5  # footprints of 1-2 texels
    uv = s.points[:, :2] / SIZE
    want = f(uv[:, 0], uv[:, 1]) * factor
    err = np.abs(s.colors - want).max(1)
    assert np.quantile(err, 0.99) <= PREFILTERED_ATOL and err.max() < 0.03, (name, np.quantile(err, 0.99), err.max())
    # the UV is interpolated, not taken from a corner: reading at the face's first vertex is far off
    corner = f(*m.vertex_uvs[m.faces[s.face_id, 0]].T.astype(float)) * factor
    assert name == "vertex" or np.abs(s.colors - corner).max(1).mean() > 2 * PREFILTERED_ATOL


def test_mip_level_follows_spacing_so_fine_checkers_do_not_alias():
    """A 64×64-cell checkerboard sampled at ~1 sample per 4 cells: level-0 reads are 0 or 1 (aliasing),
    prefiltered reads are near the box-filtered mean 0.5; dense samples still resolve the cells."""
    tex = texkit.checker_texture(256, 256, 64)
    m = texkit.textured_plane(tex, n=4, size=SIZE)
    coarse = area_weighted(m, n=300, seed=1)
    assert coarse.spacing.mean() * 64 / SIZE > 2  # several cells per sample
    assert np.abs(coarse.colors[:, 0] - 0.5).max() < 0.2
    level0 = bilinear(mip_pyramid(tex)[0], coarse.points[:, :2] / SIZE)[:, 0]
    assert np.abs(level0 - 0.5).mean() > 0.3  # what an unfiltered read would give
    dense = area_weighted(m, n=200_000, seed=1)  # 0.05 cells per sample: level 0
    assert np.abs(dense.colors[:, 0] - 0.5).mean() > 0.3


def test_vertex_colours_where_there_is_no_texture():
    V, F, uv = texkit.grid_plane(3, SIZE)
    vc = np.zeros((len(V), 4), np.uint8)
    vc[:, 0] = np.round(V[:, 0] / SIZE * 255)
    vc[:, 3] = 255
    from splatbridge.artifacts import Mesh

    s = area_weighted(Mesh(V, F, vertex_colors=vc), n=200)
    assert np.abs(s.colors[:, 0] - s.points[:, 0] / SIZE).max() < 2.5 / 255


def test_gaussians_take_sample_and_face_colours_as_sh_dc():
    tex, f = texkit.smooth_texture()
    m = texkit.textured_plane(tex, n=6, size=SIZE)
    s = area_weighted(m, n=300)
    g = from_samples(s, sh_degree=2)
    assert np.allclose(g.sh[:, 0], (s.colors - 0.5) / SH_C0, atol=1e-5)
    assert np.all(g.sh[:, 1:] == 0)
    gf = from_mesh_faces(m, sh_degree=1)
    centroids = m.vertices[m.faces].mean(1)[:, :2] / SIZE
    # the face colour is the texture averaged over the face (mip level of √A ≈ 12 texels): near f(centroid)
    rgb = 0.5 + SH_C0 * gf.sh[:, 0]
    assert np.abs(rgb - f(centroids[:, 0], centroids[:, 1])).max() < 0.06
    assert np.all(gf.sh[:, 1:] == 0)
