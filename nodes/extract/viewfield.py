"""The view opacity field: how opaque the Gaussians are *in front of* a 3D point, seen from every camera.

Gaussian Opacity Fields (Yu et al. 2024) define the opacity of a point as the minimum over training views
of the opacity accumulated along the camera ray up to that point. Here each view's accumulated opacity
along a pixel ray is modelled from what the rasteriser renders for that pixel: the median depth ``D`` is
where the accumulated opacity reaches 0.5 (by definition), and it saturates at the pixel's alpha ``A``;
in between, a ramp of half-width ``band`` around ``D``:

    O_c(x) = min(A(u), clamp(0.5 + (z - D(u)) / (2 band), 0, 1))      z = camera depth of x, u = its pixel

Background pixels (A < free_alpha) are free space (O_c = 0); pixels with free_alpha <= A < alpha_min (a
silhouette edge, a gap between splats) and views that do not see x give no evidence (O_c = 1, neutral
under the minimum), so one faint pixel cannot carve a tunnel; a point that no view sees on a foreground
pixel is outside (O = 0). O(x) = min_c O_c(x): a
point is inside (O > 0.5) only when every view that sees it has it behind the surface — space carving
with the Gaussians' own depth, so it is closed by construction and its 0.5 level lies on the rendered
median depth of the most decisive view. D is interpolated bilinearly where the four pixels are all
foreground (nearest pixel otherwise), so the level set is continuous across pixels.
"""

from __future__ import annotations

import numpy as np

from .views import ViewMaps

CHUNK = 1 << 15  # points per vectorised evaluation (points x views float64 temporaries)


class ViewOpacityField:
    """Callable (M, 3) world points -> (M,) float64 opacity in [0, 1] from per-view depth/alpha maps.

    maps : rendered ViewMaps (median depth, alpha); band : ramp half-width, scene units (> 0);
    alpha_min : pixels from this alpha on carry a depth; free_alpha : pixels below it are free space;
    near : points with camera z below this are unseen.
    """

    def __init__(self, maps: ViewMaps, *, band: float, alpha_min: float = 0.5, free_alpha: float = 0.05,
                 near: float = 1e-6):
        self.depth = np.asarray(maps.depth, np.float64)
        self.alpha = np.asarray(maps.alpha, np.float64)
        self.fg = (self.depth > 0) & (self.alpha >= alpha_min)
        self.free = self.alpha < min(free_alpha, alpha_min)
        self.w2c = np.asarray(maps.w2c, np.float64)
        self.K = np.asarray(maps.intrinsics, np.float64)
        self.band = float(band)
        self.near = float(near)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, np.float64)
        if len(x) <= CHUNK:
            return self._eval(x)
        return np.concatenate([self._eval(x[i:i + CHUNK]) for i in range(0, len(x), CHUNK)])

    def _eval(self, x: np.ndarray) -> np.ndarray:
        C, H, W = self.depth.shape
        out = np.ones(len(x))
        seen = np.zeros(len(x), bool)
        for c in range(C):
            R, t = self.w2c[c, :3, :3], self.w2c[c, :3, 3]
            pc = x @ R.T + t
            z = pc[:, 2]
            fx, fy, cx, cy = self.K[c]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = fx * pc[:, 0] / z + cx - 0.5  # continuous pixel coordinate, centres at integers
                v = fy * pc[:, 1] / z + cy - 0.5
            vis = (z > self.near) & (u > -0.5) & (v > -0.5) & (u < W - 0.5) & (v < H - 0.5)
            if not vis.any():
                continue
            idx = np.flatnonzero(vis)
            u, v, z = u[idx], v[idx], z[idx]
            i0 = np.clip(np.floor(u).astype(np.int64), 0, W - 1)
            j0 = np.clip(np.floor(v).astype(np.int64), 0, H - 1)
            i1, j1 = np.minimum(i0 + 1, W - 1), np.minimum(j0 + 1, H - 1)
            fu, fv = np.clip(u - i0, 0, 1), np.clip(v - j0, 0, 1)
            ni = np.where(fu < 0.5, i0, i1)
            nj = np.where(fv < 0.5, j0, j1)
            fg_n = self.fg[c, nj, ni]
            D = self.depth[c]
            all4 = self.fg[c, j0, i0] & self.fg[c, j0, i1] & self.fg[c, j1, i0] & self.fg[c, j1, i1]
            d_bil = ((1 - fu) * (1 - fv) * D[j0, i0] + fu * (1 - fv) * D[j0, i1]
                     + (1 - fu) * fv * D[j1, i0] + fu * fv * D[j1, i1])
            d = np.where(all4, d_bil, D[nj, ni])
            a = self.alpha[c, nj, ni]
            o = np.where(fg_n, np.minimum(a, np.clip(0.5 + (z - d) / (2 * self.band), 0.0, 1.0)),
                         np.where(self.free[c, nj, ni], 0.0, 1.0))
            out[idx] = np.minimum(out[idx], o)
            seen[idx] |= fg_n
        out[~seen] = 0.0  # no view has a surface in front of or behind the point: outside
        return out
