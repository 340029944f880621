"""Textured test meshes built from analytic functions (tests of issue 23 import this by path)."""

import numpy as np

from splatbridge.artifacts import Mesh


def grid_plane(n=8, size=10.0, z=0.0):
    """(V, 3) vertices, (F, 3) faces, (V, 2) uvs of an n×n-cell square [0, size]² at height z with
    uv = (x, y) / size (OpenGL convention: v up = +y)."""
    t = np.linspace(0.0, 1.0, n + 1)
    u, v = np.meshgrid(t, t, indexing="xy")
    uv = np.stack([u.ravel(), v.ravel()], 1)
    V = np.column_stack([uv * size, np.full(len(uv), z)])
    i = np.arange(n)[None, :] + (n + 1) * np.arange(n)[:, None]
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + n + 2, i.ravel() + n + 1
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F, uv


def smooth_texture(H=64, W=48):
    """(H, W, 4) uint8 image of smooth functions of the texel centre (u, v) (v up) and the function."""

    def f(u, v):
        return np.stack([0.5 + 0.4 * np.sin(2 * np.pi * u), 0.5 + 0.4 * np.cos(2 * np.pi * v),
                         0.5 + 0.3 * np.sin(2 * np.pi * (u + v))], -1)  # periodic: REPEAT wrap is seamless

    jj, ii = np.mgrid[0:H, 0:W]
    u, v = (ii + 0.5) / W, 1.0 - (jj + 0.5) / H
    rgb = np.round(f(u, v) * 255).astype(np.uint8)
    return np.dstack([rgb, np.full((H, W), 255, np.uint8)]), f


def checker_texture(H=256, W=256, cells=64):
    """(H, W, 4) uint8 black / white checkerboard with ``cells`` cells per side."""
    jj, ii = np.mgrid[0:H, 0:W]
    c = (((ii * cells // W) + (jj * cells // H)) % 2 * 255).astype(np.uint8)
    return np.dstack([c, c, c, np.full_like(c, 255)])


def textured_plane(texture, n=8, size=10.0, factor=(1.0, 1.0, 1.0)):
    V, F, uv = grid_plane(n, size)
    return Mesh(V, F, part_colors=[list(factor)], vertex_uvs=uv, textures=[texture], part_textures=[0])
