"""reverse.prisms: closed B-rep solids for prismatic parts (a planar profile extruded along one axis).

Per part (the mesh's part ids; connected components when it has one part):

1. **Is it a prism?** An axis d such that almost all of the part's area has normals either ⊥ d (side) or ∥ d
   (the two caps), the caps at two heights, and the side explained by the mid-height profile (below).
2. **Profile.** The whole mesh is sliced at the part's mid-height (touching parts of an extracted mesh may
   share one surface there), the slice rasterised at a fine pixel (inside by scan-line parity, a signed
   distance to the slice segments), each inside pixel labelled with the part of its nearest segment. The same
   is done at ``PROFILE_SLICES`` heights between 15 % and 85 % of the part's height, and the profile is the
   zero contour (sub-pixel, skimage ``find_contours``) of the per-pixel median of those signed distance
   fields: a prism's side is the same curve at every height, so the median is a denoised profile (an
   extracted surface's scatter and local defects differ between heights): outer loops and holes. A profile
   with a rotational symmetry (a gear's z teeth) is then folded over it: each pixel near the outline is the
   mean of its z rotations (``patterns.fold_profile``; a repeat that differs from the rest, a keyway, keeps
   its own), so every tooth has the same, denoised shape and the fit tolerance follows the lower noise.
3. **Segmentation.** Each loop is cut into straight lines, circular arcs and free-form runs by region growing
   along the loop (max fit error ``tolerance``; and a line's or an arc's RMS residual at most the denoised
   profile's own noise, so a run that is neither within the noise is free-form). A fit error alone cannot tell
   an involute flank from an arc (a 20°-involute gear flank of module 2 lies within 0.024 mm of its best
   circle), so an arc is kept only when it is *anchored*: it spans at least ``min_arc_span_deg``, or it fits
   (within the tolerance) a circle about the centre of an anchored arc of the same part (tip and root arcs
   about a bore). Unanchored arcs join the free-form runs, which become B-spline edges. A line concentric with
   an anchor within the tolerance and the noise is an arc about it. A free-form run's straight end stretch
   becomes a line of its own where the curvature starts at its end (``split_line_ends``: a gear's radial flank
   below the base circle, tangent to the involute).
   **Gears.** A folded loop with involute teeth is rebuilt as a gear's outline instead
   (``gear_teeth.fit_teeth``): tip and root circles about the pattern's centre, the base circle and a tooth's
   half-width fitted to the whole loop, kept when its teeth's 0.9-quantile distance to it is within the side's
   own scatter about the profile (the extraction rounds the teeth's corners; the outline keeps them sharp).
   Its flanks are involute B-splines, its tips and roots arcs, its flanks below the base circle radial lines;
   a tooth that differs from the rest (a missing tooth, a defect) keeps its measured outline.
   A gear that is a standard one (``gear_standards.fit_standard``: ISO 53's 20° basic rack, an ISO 54 module)
   is rebuilt as that gear: the extraction offsets the surface (the bridge's TSDF: teeth 0.1-0.2 mm thin, tips
   0.5 mm low), which the free fit takes as the gear's shape; the standard outline offset by a fitted distance
   must explain the loop within the same tolerance, and is built without the offset.
4. **Solid.** Edges meet at shared junction points (curve intersections, or projections), the outer wire
   and the hole wires make a planar face, extruded between the cap heights: a closed solid by construction.
   Extruded B-spline edges give surfaces of linear extrusion, converted to B-spline surfaces
   (``ShapeCustom.ConvertToBSpline``); lines give planes, arcs cylinders, the caps planes.

The result is a compound of one solid per prismatic part; parts that are not prisms are reported in
``info["parts"]`` with the reason (not built).
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from splatbridge import InputError, NodeError, node, progress
from splatbridge.artifacts import BRep, Mesh, Primitives, SurfaceSamples

from ..mesh.io import UNIT_TO_MM
from .brep import _area, _faces_of, _frame, _surface_type
from .brep import brep as reverse_brep
from .gear_standards import fit_standard
from .gear_teeth import fit_teeth, outline_runs
from .patterns import fold_profile

MAX_PIXELS = 4000  # raster side cap (pixels) per part
# profile loops smaller than these shares of the part's largest outer loop (islands) or of their outer loop
# (holes) are dropped: on the bridge's TSDF mesh, mislabelled triangles where gears touch leave islands up to
# 2.4 % of a planet's profile and holes up to 0.3 % (the true holes: 5 % and 78 %)
MIN_ISLAND = 0.05
MIN_HOLE = 0.005


# ------------------------------------------------------------------------------------ part geometry


def part_groups(mesh: Mesh) -> list[tuple[int, str, np.ndarray]]:
    """[(label, name, face indices)]: by part id when the mesh has several parts, else connected components."""
    fp = np.asarray(mesh.face_part)
    ids = np.unique(fp)
    if len(ids) > 1:
        return [(int(k), mesh.part_names[k] if k < len(mesh.part_names) else f"part_{k}", np.flatnonzero(fp == k)) for k in ids]
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    # merge coincident vertices (per-face tessellations repeat them) before the face-vertex graph
    _, vid = np.unique(np.round(mesh.vertices / max(_diag(mesh.vertices), 1e-300) * 1e7).astype(np.int64), axis=0, return_inverse=True)
    F = vid.reshape(-1)[mesh.faces]
    nF, nV = len(F), int(F.max()) + 1
    g = coo_matrix((np.ones(3 * nF), (np.repeat(np.arange(nF), 3), F.reshape(-1))), shape=(nF, nV)).tocsr()
    n, lab = connected_components(g @ g.T, directed=False)
    name = mesh.part_names[0] if mesh.part_names else "part"
    groups = [np.flatnonzero(lab == k) for k in range(n)]
    groups.sort(key=len, reverse=True)
    return [(k, name if n == 1 else f"{name}_{k}", g_) for k, g_ in enumerate(groups)]


def _diag(V: np.ndarray) -> float:
    return float(np.linalg.norm(V.max(0) - V.min(0))) if len(V) else 0.0


def _tri_normals(T: np.ndarray):
    c = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    a = 0.5 * np.linalg.norm(c, axis=1)
    n = c / np.maximum(2 * a, 1e-300)[:, None]
    return n, a


def prism_axis(N: np.ndarray, A: np.ndarray, cap_cos: float, side_sin: float):
    """(axis d, share of the area whose normal is ∥ d or ⊥ d) maximising that share over candidate axes
    (eigenvectors of Σ a n nᵀ and the normals of the largest triangles), refined by least squares."""
    M = (N * A[:, None]).T @ N
    cands = list(np.linalg.eigh(M)[1].T) + list(N[np.argsort(-A)[:12]])
    best, share, key = None, -1.0, None
    tot = max(A.sum(), 1e-300)
    for d in cands:
        c = N @ d
        cap, side = np.abs(c) >= cap_cos, np.abs(c) <= side_sin
        if not cap.any():
            continue
        s = float(A[cap | side].sum() / tot)
        # ties (a box: every axis explains all of it): the axis with caps on both sides, the larger caps
        k = (round(s, 3), float(min(A[c >= cap_cos].sum(), A[c <= -cap_cos].sum())))
        if key is None or k > key:
            best, share, key = d / np.linalg.norm(d), s, k
    if best is None:
        return None, 0.0
    c = N @ best
    cap, side = np.abs(c) >= cap_cos, np.abs(c) <= side_sin
    Ms = (N[side] * A[side, None]).T @ N[side] - (N[cap] * A[cap, None]).T @ N[cap]
    d = np.linalg.eigh(Ms)[1][:, 0]
    d = d if d @ best > 0 else -d
    c = np.abs(N @ d)
    return d, float(A[(c >= cap_cos) | (c <= side_sin)].sum() / tot)


def _wmedian(x: np.ndarray, w: np.ndarray) -> float:
    o = np.argsort(x)
    cw = np.cumsum(w[o])
    return float(x[o][np.searchsorted(cw, 0.5 * cw[-1])])


# ------------------------------------------------------------------------------------ slicing and contours


def slice_segments(V: np.ndarray, F: np.ndarray, d: np.ndarray, h: float):
    """Segments (S, 2, 3) where the plane x·d = h cuts the triangles V[F], and the index of each one's triangle."""
    hv = V @ d - h
    hv[np.abs(hv) < 1e-12] = 1e-12  # no vertex exactly on the plane
    s = hv[F] > 0
    cut = np.flatnonzero(s.any(1) & ~s.all(1))
    T, H, S = V[F[cut]], hv[F[cut]], s[cut]
    # the lone vertex (the one on its own side) and the two edges from it
    lone = np.where(S.sum(1) == 1, np.argmax(S, 1), np.argmin(S, 1))
    r = np.arange(len(cut))
    a, b, c = lone, (lone + 1) % 3, (lone + 2) % 3
    def cross(i, j):
        t = (H[r, i] / (H[r, i] - H[r, j]))[:, None]
        return T[r, i] + t * (T[r, j] - T[r, i])
    return np.stack([cross(a, b), cross(a, c)], 1), cut


def _densify(a: np.ndarray, b: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every <= step along the segments a[k] -> b[k] (both ends included), and each point's segment k."""
    m = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step)).astype(np.int64)
    kk = np.repeat(np.arange(len(a)), m + 1)
    tt = (np.arange((m + 1).sum()) - np.repeat(np.cumsum(m + 1) - (m + 1), m + 1)) / np.repeat(m, m + 1)
    return a[kk] + tt[:, None] * (b[kk] - a[kk]), kk


def _pixels_of(Q: np.ndarray, lo: np.ndarray, px: float, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) mask of the window's pixels that the points Q fall in."""
    ij = np.floor((Q - lo) / px).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < shape[0])
    hit = np.zeros(shape, bool)
    hit[ij[ok, 1], ij[ok, 0]] = True
    return hit


# the pixel queries of part_field run on every core (scipy's workers): each pixel's answer is its own query's, so the
# field is the same whatever the count (on the demo's mesh: 31.6 -> 20.8 s wall, the same B-rep)
QUERY_WORKERS = -1


def part_field(seg2: np.ndarray, seg_part: np.ndarray, part: int, lo: np.ndarray, hi: np.ndarray, px: float,
               seg_normal: np.ndarray | None = None, clip: float | None = None, mask: np.ndarray | None = None):
    """Signed distance (H, W), clipped to +-clip (default 4 px), of the pixel centres of the window [lo, hi] to
    the region inside the slice (segments seg2 (S, 2, 2)) whose nearest segment belongs to ``part``: positive
    inside it. With ``mask`` (H, W) only those pixels are computed (the rest nan)."""
    W = int(np.ceil((hi[0] - lo[0]) / px)) + 1
    H = int(np.ceil((hi[1] - lo[1]) / px)) + 1
    clip = 4 * px if clip is None else clip
    # inside: scan-line parity (crossings left of the window count; right of it do not)
    a, b = seg2[:, 0], seg2[:, 1]
    y0, y1 = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    r0 = np.clip(np.ceil((y0 - lo[1]) / px - 0.5), 0, H).astype(np.int64)
    r1 = np.clip(np.ceil((y1 - lo[1]) / px - 0.5), 0, H).astype(np.int64)  # rows r0 .. r1-1 cross
    cnt = r1 - r0
    k = np.repeat(np.arange(len(seg2)), cnt)
    rows = np.repeat(r0, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    yc = lo[1] + (rows + 0.5) * px
    t = (yc - a[k, 1]) / (b[k, 1] - a[k, 1])
    xc = a[k, 0] + t * (b[k, 0] - a[k, 0])
    cols = np.clip(np.ceil((xc - lo[0]) / px - 0.5), 0, W).astype(np.int64)
    D = np.zeros((H, W + 1), np.int32)
    np.add.at(D, (rows, cols), 1)
    inside = (np.cumsum(D, 1)[:, :W] % 2) == 1
    # distance to the slice and the part of the nearest segment (segments densified to px / 3)
    Q, kk = _densify(a, b, px / 3)
    pix = np.arange(H * W) if mask is None else np.flatnonzero(mask.ravel())
    G = np.c_[lo[0] + (pix % W + 0.5) * px, lo[1] + (pix // W + 0.5) * px]
    ins = inside.ravel()[pix]
    tree = cKDTree(Q)
    dist, j = tree.query(G, workers=QUERY_WORKERS)
    lab = seg_part[kk[j]]
    if seg_normal is not None:  # near the slice: the nearest segment that has the pixel on its inner side (where
        near = np.flatnonzero((dist < 8 * px) & ins)  # two parts nearly touch, a pixel inside one lies
        other = seg_part[kk] != part  # within a pixel of the other's outline, on its outer side); only within
        if len(near) and other.any():  # 12 px of another part's outline (elsewhere every candidate is this part's)
            from scipy.ndimage import distance_transform_edt

            hit = _pixels_of(Q[other], lo, px, (H, W))
            near = near[(distance_transform_edt(~hit) < 12).ravel()[pix[near]]] if hit.any() else near[:0]
        elif len(near):
            near = near[:0]
        if len(near):
            _, jj = tree.query(G[near], k=24, workers=QUERY_WORKERS)
            inner = np.einsum("nkc,nkc->nk", G[near][:, None, :] - Q[jj], seg_normal[kk[jj]]) <= 0
            first = np.where(inner.any(1), np.argmax(inner, 1), 0)
            lab[near] = seg_part[kk[jj[np.arange(len(near)), first]]]
    dist = np.minimum(dist, clip)
    f = np.full(H * W, np.nan)
    f[pix] = np.where(ins & (lab == part), dist, -dist)
    return f.reshape(H, W)


def field_loops(f: np.ndarray, lo: np.ndarray, px: float) -> list[np.ndarray]:
    """Closed sub-pixel zero contours (lists of (M, 2) uv arrays) of the field f (positive inside)."""
    from skimage.measure import find_contours

    f = f.copy()
    f[0, :] = f[-1, :] = f[:, 0] = f[:, -1] = -px  # closed contours only
    loops = []
    for c in find_contours(f, 0.0):
        if len(c) < 8 or np.abs(c[0] - c[-1]).max() > 1e-9:
            continue
        loops.append(np.c_[lo[0] + (c[:-1, 1] + 0.5) * px, lo[1] + (c[:-1, 0] + 0.5) * px])
    return loops


def _signed_area(P: np.ndarray) -> float:
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def nest_loops(loops: list[np.ndarray], min_area: float):
    """[(outer loop, [hole loops])] by containment depth (even: outer, odd: hole); loops under min_area dropped."""
    from matplotlib.path import Path as MPath

    loops = [L for L in loops if abs(_signed_area(L)) >= min_area]
    paths = [MPath(L) for L in loops]
    areas = [abs(_signed_area(L)) for L in loops]
    parent, depth = [], []
    for i, L in enumerate(loops):
        cont = [j for j in range(len(loops)) if j != i and areas[j] > areas[i] and paths[j].contains_point(L[0])]
        depth.append(len(cont))
        parent.append(min(cont, key=lambda j: areas[j]) if cont else -1)
    out = []
    big = max([areas[i] for i in range(len(loops)) if depth[i] % 2 == 0], default=0.0)
    for i in range(len(loops)):
        if depth[i] % 2 == 0 and areas[i] >= MIN_ISLAND * big:
            out.append((loops[i], [loops[j] for j in range(len(loops)) if parent[j] == i and depth[j] % 2 == 1
                                   and areas[j] >= MIN_HOLE * areas[i]]))
    return out


# ------------------------------------------------------------------------------------ profile from many heights


# the profile is the median over this many slices, spread evenly between these shares of the part's height (away
# from cap fillets and chamfers). A prism's side is the same curve at every height, so the median over heights is
# a denoised profile: on the bridge's TSDF gears the mid-height contour lies 0.22-0.30 mm (median) from the CAD
# profile, the 11-slice median 0.14-0.20 mm (TSDF errors are correlated over height: adjacent slices 0.5-0.8, the
# farthest 0.35-0.5, so not the sqrt(11) of independent slices)
PROFILE_SLICES = 11
PROFILE_SPAN = (0.15, 0.85)
DENOISE_BAND = 3.0  # the median field is exact where it lies within this many tolerances of every slice's outline
# a profile with a rotational symmetry (a gear's teeth) is folded over it (patterns.fold_profile): its repeats'
# average. Its fit tolerance is then this share of the unfolded rule (2x the side's median distance to the
# profile), floor 1.5 pixels: the surface's scatter about the profile is unchanged by the fold, the profile's own
# scatter is not (it falls by sqrt(n): 0.07 -> 0.02-0.04 mm on the bridge's TSDF gears). Chosen on the bridge's
# TSDF demo mesh only (type accuracy, share 1: 0.694, 0.7: 0.685, 0.5: 0.733, 0.35: 0.720; without the fold
# 0.681); held out: benchmarks/results/reverse.md. Tried and left: on folded profiles, a 90° span for arcs not
# concentric with another (the flanks there fit arcs of R 2.3-3.9 mm over 60-80°): the demo mesh 0.783, the
# held-out TSDF mesh 0.741, but the held-out geneva_drive 0.882 -> 0.857 (its locking arcs span under 90°)
FOLD_PATTERNS = True
FOLDED_TOLERANCE = 0.5
FOLD_SIDE_LOSS = 0.15  # a fold is rejected when it leaves this share less of the part's side area on the profile (the TSDF
# gears of four bridge gearboxes: 0-5.3 % less for the right fold; a ring folded about a centre 0.84 mm off: 33 %)
GEAR_TEETH = True  # a folded loop that fits an involute gear's outline is rebuilt as it (gear_teeth.fit_teeth)
GEAR_STANDARDS = True  # ... and as the standard gear it is, when it is one (gear_standards.fit_standard)


def _slice2d(V, F, N, d, x, y, h, face_label, lo, hi, px):
    """The whole mesh's slice at height h in the frame (x, y): segments (S, 2, 2) in the window's rows (parity
    needs every crossing of a row), their triangles' part labels and outward in-plane normals."""
    seg, tri = slice_segments(V, F, d, h)
    seg2 = np.stack([seg @ x, seg @ y], -1)
    near = (seg2[:, :, 1].max(1) >= lo[1] - 8 * px) & (seg2[:, :, 1].min(1) <= hi[1] + 8 * px)
    n2 = np.stack([N[tri] @ x, N[tri] @ y], -1)
    n2 /= np.maximum(np.linalg.norm(n2, axis=1, keepdims=True), 1e-300)
    return seg2[near], face_label[tri][near], n2[near]


def slice_field(V, F, N, d, x, y, h, face_label, lab, lo, hi, px, clip=None, mask=None):
    """part_field of the whole mesh's slice at height h (touching parts: each pixel labelled by its nearest
    segment with it on its inner side)."""
    seg2, sp, n2 = _slice2d(V, F, N, d, x, y, h, face_label, lo, hi, px)
    return part_field(seg2, sp, lab, lo, hi, px, n2, clip=clip, mask=mask)


def median_field(V, F, N, d, x, y, heights, face_label, lab, lo, hi, px, band, f0):
    """The median over ``heights`` of the slices' signed distance fields (clipped at +-band), computed within band
    of any slice's outline (f0, the mid-height slice's field clipped at band, fills the rest), and the noise left
    in it: half the median |difference| of the lower and the upper half's median fields on its zero contour
    (pixels within one of it)."""
    from scipy.ndimage import distance_transform_edt

    sl = [_slice2d(V, F, N, d, x, y, h, face_label, lo, hi, px) for h in heights]
    hit = np.zeros(f0.shape, bool)
    for seg2, sp, _ in sl:  # pixels the slices' outlines of this part pass through, then within band of them
        hit |= _pixels_of(_densify(seg2[sp == lab, 0], seg2[sp == lab, 1], 0.5 * px)[0], lo, px, f0.shape)
    mask = (np.abs(f0) < band) | (distance_transform_edt(~hit) * px < band + px)
    fs = np.empty((len(heights),) + f0.shape, np.float32)
    for i, (seg2, sp, n2) in enumerate(sl):
        fs[i] = np.where(mask, part_field(seg2, sp, lab, lo, hi, px, n2, clip=band, mask=mask), f0)
    fm = np.median(fs, 0).astype(float)
    h2 = len(heights) // 2
    on = np.abs(fm) < px
    noise = math.nan
    if on.any() and h2:
        noise = 0.5 * float(np.median(np.abs(np.median(fs[:h2], 0) - np.median(fs[-h2:], 0))[on]))
    return fm, noise


# ------------------------------------------------------------------------------------ loop segmentation


# a run's fit error is this quantile of its |residuals|: the bridge's TSDF profile has a few points 2-3x the
# typical scatter (max: its 0.4 mm tolerance broke every bore and the ring's rim into pieces)
ERR_QUANTILE = 0.9
# each part is built at these multiples of its fit tolerance until BRepCheck accepts the solid
TOL_RETRIES = (1.0, 1.5, 2.5)
MAX_VOLUME_OFF = 0.03  # ... and until its volume is within this share of the profile's area times the height


def _err(res: np.ndarray) -> float:
    """The fit error of a run: this quantile of |residual| (1: the max)."""
    a = np.abs(res)
    if ERR_QUANTILE >= 1:
        return float(a.max())
    k = min(len(a) - 1, int(ERR_QUANTILE * len(a)))
    return float(np.partition(a, k)[k])


def fit_line(Q: np.ndarray, rms: bool = False):
    o = Q.mean(0)
    _, _, vt = np.linalg.svd(Q - o, full_matrices=False)
    t = vt[0]
    res = np.abs((Q - o) @ np.array([-t[1], t[0]]))
    e = _err(res)
    if not rms:
        return (o, t), e
    # rms: (RMS, RMS of the residuals up to the fit error's quantile: a few corner points do not count)
    return (o, t), e, float(np.sqrt(np.mean(res ** 2))), float(np.sqrt(np.mean(res[res <= e] ** 2)))


def fit_circle(Q: np.ndarray, centre: np.ndarray | None = None):
    """((centre, radius), max |distance − radius|): algebraic fit + 3 Gauss-Newton steps, or the radius about a
    given centre."""
    if centre is not None:
        r = np.linalg.norm(Q - centre, axis=1)
        R = float(r.mean())
        return (np.asarray(centre, float), R), _err(r - R)
    o = Q.mean(0)
    X = Q - o
    A = np.c_[2 * X, np.ones(len(X))]
    try:
        sol = np.linalg.lstsq(A, (X ** 2).sum(1), rcond=None)[0]
    except np.linalg.LinAlgError:
        return None, math.inf
    c = sol[:2]
    R = math.sqrt(max(sol[2] + c @ c, 1e-300))
    for _ in range(3):
        v = X - c
        r = np.linalg.norm(v, axis=1)
        J = np.c_[-v / np.maximum(r, 1e-300)[:, None], -np.ones(len(X))]
        step = np.linalg.lstsq(J, -(r - R), rcond=None)[0]
        c, R = c + step[:2], R + step[2]
    r = np.linalg.norm(X - c, axis=1)
    return (c + o, float(abs(R))), _err(r - abs(R))


# a run that fits both a line and an arc within the tolerance is an arc when the line's RMS exceeds the arc's by
# this factor (involute flanks: sagitta 0.1-0.2 mm over 3-5 mm, within the tolerance of their chord)
LINE_RMS_RATIO = 1.25
# a line (or an arc) must explain its points to within the denoised profile's own noise: its RMS residual (up to
# the fit error's quantile) at most this many times the profile noise (``median_field``; floor LINE_RMS_FLOOR
# pixels). Within the fit tolerance alone a bowed run (an involute flank: sagitta 0.1-0.2 mm over 3-5 mm on the
# bridge's gears) passes as a line
LINE_RMS_NOISE = 1.0
LINE_RMS_FLOOR = 0.5


def _fit_run(Q: np.ndarray, tol: float, rmax: float, line_rms: float = math.inf):
    """('line'|'arc', params, error) of the simplest fit within tol (and, RMS up to the error's quantile, within
    line_rms), or None."""
    if len(Q) < 3:
        return None
    lp, le, lr, lt = fit_line(Q, rms=True)
    cp, ce = fit_circle(Q)
    arc_ok = cp is not None and ce <= tol and cp[1] <= rmax
    if arc_ok:
        cres = np.abs(np.linalg.norm(Q - cp[0], axis=1) - cp[1])
        cr = float(np.sqrt(np.mean(cres ** 2)))
        arc_ok = float(np.sqrt(np.mean(cres[cres <= ce] ** 2))) <= line_rms
    if arc_ok and le <= tol:
        if lr > LINE_RMS_RATIO * cr:
            return ("arc", cp, ce)
    # the line unless the arc fits clearly better (a gently curved run within tol of its chord is no line)
    if le <= tol and not (arc_ok and le > 2 * ce + 0.25 * tol) and lt <= line_rms:
        return ("line", lp, le)
    if arc_ok:
        return ("arc", cp, ce)
    return None


CORNER_DEG = 30.0  # a loop point turning more than this (over ±3 tolerances of arc length) is a corner


def _grow(Pc: np.ndarray, i: int, end: int, min_pts: int, tol: float, rmax: float,
          line_rms: float = math.inf) -> int | None:
    """The largest j <= end such that Pc[i..j] fits a line or an arc within tol (None: not min_pts)."""
    if i + min_pts > end or _fit_run(Pc[i:i + min_pts + 1], tol, rmax, line_rms) is None:
        return None
    lo, hi, g = i + min_pts, None, min_pts
    while True:
        j = min(i + 2 * g, end)
        if _fit_run(Pc[i:j + 1], tol, rmax, line_rms) is None:
            hi = j
            break
        lo = j
        if j == end:
            break
        g *= 2
    if hi is not None:
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if _fit_run(Pc[i:mid + 1], tol, rmax, line_rms) is None:
                hi = mid
            else:
                lo = mid
    return lo


def loop_corners(P: np.ndarray, tol: float, corner_deg: float = CORNER_DEG) -> np.ndarray:
    """Indices of the corners of a closed loop: local maxima of the turning angle over ±3 tolerances."""
    n = len(P)
    step = float(np.median(np.linalg.norm(np.diff(np.r_[P, P[:1]], axis=0), axis=1)))
    k = max(2, int(round(3 * tol / max(step, 1e-300))))
    u1, u2 = P - np.roll(P, k, 0), np.roll(P, -k, 0) - P
    turn = np.abs(np.arctan2(u1[:, 0] * u2[:, 1] - u1[:, 1] * u2[:, 0], (u1 * u2).sum(1)))
    from scipy.ndimage import maximum_filter1d

    peak = (turn >= np.deg2rad(corner_deg)) & (turn >= maximum_filter1d(turn, 2 * k + 1, mode="wrap"))
    idx = np.flatnonzero(peak)
    if len(idx) > 1:  # plateaus: keep the first of each run within k
        keep = np.r_[True, np.diff(idx) > k]
        if idx[-1] - idx[0] >= n - k:
            keep[0] = False if len(idx) > 1 and keep[1:].any() else keep[0]
        idx = idx[keep]
    return idx if len(idx) else np.array([int(np.argmax(turn))])


def segment_loop(P: np.ndarray, tol: float, min_len: float, rmax: float, line_rms: float = math.inf):
    """Cut a closed loop P (n, 2) at its corners, then each piece into runs of lines, arcs and free points by
    greedy region growing; returns (P rolled to start at a corner, runs [{kind: line|arc|free, idx: (i0, i1)
    into the closed loop (index n = 0), params}])."""
    n = len(P)
    corners = loop_corners(P, tol)
    P = np.roll(P, -int(corners[0]), 0)
    cuts = list(np.sort((corners - corners[0]) % n)) + [n]
    Pc = np.r_[P, P[:1]]  # closed: index n is the start again
    step = float(np.median(np.linalg.norm(np.diff(Pc, axis=0), axis=1)))
    min_pts = max(4, int(math.ceil(min_len / max(step, 1e-300))))
    runs = []
    for a, end in zip(cuts[:-1], cuts[1:]):
        i, free_from = a, None
        while i < end:
            best = _grow(Pc, i, end, min_pts, tol, rmax, line_rms)
            if best is None:
                if free_from is None:
                    free_from = i
                i += 1
                continue
            if free_from is not None:
                runs.append({"kind": "free", "idx": (free_from, i)})
                free_from = None
            kind, prm, err = _fit_run(Pc[i:best + 1], tol, rmax, line_rms)
            runs.append({"kind": kind, "idx": (i, best), "params": prm, "err": err})
            i = best
        if free_from is not None:
            runs.append({"kind": "free", "idx": (free_from, end)})
    merged = []  # free runs on both sides of a corner stay apart (the corner is a junction)
    for r in runs:
        if merged and r["kind"] == "free" and merged[-1]["kind"] == "free" and r["idx"][0] not in cuts:
            merged[-1]["idx"] = (merged[-1]["idx"][0], r["idx"][1])
        else:
            merged.append(r)
    return P, merged


def _arc_span(Q: np.ndarray, c: np.ndarray) -> float:
    a = np.unwrap(np.arctan2(Q[:, 1] - c[1], Q[:, 0] - c[0]))
    return float(abs(a[-1] - a[0]))


ANCHOR_SPAN_DEG = 300.0


def anchor_arcs(loops: list[tuple[np.ndarray, list[dict]]], tol: float, min_span: float, line_rms: float = math.inf):
    """Keep an arc when it spans >= min_span (rad) or fits, within tol, a circle about the centre of a circle
    of the part (a loop that is one circle, or an arc of at least ANCHOR_SPAN_DEG: a bore, a rim), refit about
    it; other arcs become free-form. Adjacent free runs are merged. In place. (Anchors are whole circles only:
    on the bridge's TSDF mesh the rounded tooth tips are 0.5-2 mm arcs spanning over 60°.)"""
    centres = []
    for P, runs in loops:
        Pc = np.r_[P, P[:1]]
        cp, ce = fit_circle(P)
        if cp is not None and ce <= tol:
            centres.append(cp[0])
        for r in runs:
            if r["kind"] == "arc":
                Q = Pc[r["idx"][0]:r["idx"][1] + 1]
                r["span"] = _arc_span(Q, r["params"][0])
                if r["span"] >= min_span:
                    r["anchored"] = "span"
                    if r["span"] >= np.deg2rad(ANCHOR_SPAN_DEG):
                        centres.append(r["params"][0])
    for P, runs in loops:
        Pc = np.r_[P, P[:1]]
        for r in runs:
            if r["kind"] not in ("arc", "line") or r.get("anchored"):
                continue
            Q = Pc[r["idx"][0]:r["idx"][1] + 1]
            # a short line tangent to a circle about an anchor fits both (a ring gear's 1.4 mm tip lies 0.005 mm
            # from its chord): the concentric arc wins when it fits at least as well, or within the tolerance and
            # the noise as a line must (v5: a 1.1-1.3 mm tip arc of the CAD gearbox lay 0.009 mm from its
            # concentric circle and 0.008 mm from its chord, pixel noise, and was a plane)
            lim = tol if r["kind"] == "arc" else r["err"]
            for c in centres:
                prm, err = fit_circle(Q, c)
                if r["kind"] == "line" and err > lim and err <= tol and np.isfinite(line_rms):
                    res = np.abs(np.linalg.norm(Q - prm[0], axis=1) - prm[1])
                    if float(np.sqrt(np.mean(res[res <= err] ** 2))) <= line_rms:
                        lim = err
                if err <= lim:
                    r["kind"], r["params"], r["err"], r["anchored"] = "arc", prm, err, "concentric"
                    break
            else:
                if r["kind"] == "arc":
                    r["kind"] = "free"
        merged = []
        for r in runs:
            if merged and r["kind"] == "free" and merged[-1]["kind"] == "free":
                merged[-1]["idx"] = (merged[-1]["idx"][0], r["idx"][1])
            else:
                merged.append(r)
        runs[:] = merged  # a free run ending the loop and one starting it stay two B-splines (they meet at a point)


def _line_prefix(Q: np.ndarray, tol: float, rmax: float, line_rms: float, min_pts: int) -> int:
    """The largest j >= min_pts such that Q[0..j] is a line (within tol and line_rms, and no arc that fits it
    clearly better, as _fit_run, and bows off the chord by LINE_BOW tolerances), 0 when there is none: the
    first such j up to 3 min_pts (a few points of a rounded corner at the start can make the shortest prefixes
    an arc), then doubling and bisection."""
    def line(j):
        q = Q[:j + 1]
        _, le, lr, lt = fit_line(q, rms=True)
        if le > tol or lt > line_rms:
            return False
        cp, ce = fit_circle(q)
        if cp is None:
            return True
        cr = float(np.sqrt(np.mean((np.linalg.norm(q - cp[0], axis=1) - cp[1]) ** 2)))
        better = lr > LINE_RMS_RATIO * cr or le > 2 * ce + 0.25 * tol  # _fit_run's "the arc fits clearly better"
        chord = float(np.linalg.norm(q[-1] - q[0]))
        return not (better and chord * chord / (8 * cp[1]) >= LINE_BOW * tol)  # ... and bows off the chord

    n = len(Q) - 1
    lo = next((j for j in range(min_pts, min(n, 3 * min_pts) + 1) if line(j)), 0)
    if not lo:
        return 0
    hi, g = None, lo  # from the first line on: doubling, then bisection (as _grow)
    while lo < n:
        j = min(lo + g, n)
        if not line(j):
            hi = j
            break
        lo, g = j, 2 * g
    while hi is not None and hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if line(mid) else (lo, mid)
    return lo


SPLIT_LINE_ENDS = True
CONCENTRIC_LINES = True
# the split judges where a curvature starts at a fraction of a tolerance, so it runs only on a profile whose own
# noise (median_field's) is at most this share of the fit tolerance: the CAD tessellations' 0.0002 mm against
# 0.10-0.13 mm (0.002), not the bridge's TSDF meshes' 0.07 against 0.3 (0.23), where the onsets it found were
# the extraction's rounded corners and its straight-looking flanks became planes (type accuracy on the demo mesh
# at 6d06598: 0.695 without the split, 0.684 with it; on the held-out TSDF mesh 0.660 / 0.659)
SPLIT_MAX_NOISE = 0.1
# a straight stretch at the end of a free-form run is a line of its own when a line then an arc explain it and
# the rest next to it (a window twice its length) with an RMS this many times smaller than one arc does: the
# curvature starts where the stretch ends. A smooth curve whose curvature is small near an end (an involute
# flank towards its tip) is straight there within the noise too, but one arc follows it as well: it stays
# free-form
SPLIT_RMS_RATIO = 2.0
# ... and when the rest's curvature right after it (a circle over as long a stretch), continued over the stretch's
# length, would put the stretch this many tolerances off its chord (an involute near its tip: radius 7-10 mm, a
# 0.6 mm stretch 0.005 mm; the involute just past the base circle: radius ~3 mm, a 1.4 mm radial flank 0.08 mm)
SPLIT_SAGITTA = 0.25
# ... and when that curvature's radius is at least this many fit tolerances: a bend within a few tolerances (the
# surface's own scatter about its profile) is the extraction's smoothing, not a feature (the bridge's TSDF mesh
# rounds every tooth corner at R 0.4-3 mm, 1-9 tolerances; split there, its straight-looking flanks became
# planes: type accuracy 0.667 -> 0.661. The CAD gearboxes' involutes bend at R 2-4 mm past the base circle,
# 20-36 tolerances)
SPLIT_MIN_RADIUS = 10.0
# a prefix of a free-form run is a line unless an arc fits it clearly better (as _fit_run) and bows off its chord
# by at least this many tolerances: on an exact profile a circle of a huge radius fits the raster's own error
# 1.25x better than the line (a 5 mm straight stretch: 0.0004 mm either way)
LINE_BOW = 0.05


def _circle_sse(Q: np.ndarray) -> float:
    """Sum of squared residuals of Q about its best circle (inf when there is none)."""
    cp, _ = fit_circle(Q)
    return float(np.sum((np.linalg.norm(Q - cp[0], axis=1) - cp[1]) ** 2)) if cp is not None else math.inf


def split_line_ends(loops: list[tuple[np.ndarray, list[dict]]], tol: float, min_len: float, rmax: float,
                    line_rms: float):
    """Give a free-form run's straight end stretches (at least min_len, a line within tol and line_rms) to lines
    of their own where the curvature starts at the stretch's end: a line then an arc explain the stretch and as
    much of the rest SPLIT_RMS_RATIO times better (RMS) than one arc, and the curve after the split, of radius at
    least SPLIT_MIN_RADIUS tolerances, would bow the stretch by SPLIT_SAGITTA tolerances. A radial flank below a
    gear's base circle meets the involute tangent (G1): region growing from the corner fits both as one gently
    curved run, which the span rule then leaves free-form. The rest of the run stays free-form and keeps at
    least min_len. In place."""
    for P, runs in loops:
        Pc = np.r_[P, P[:1]]
        step = float(np.median(np.linalg.norm(np.diff(Pc, axis=0), axis=1)))
        min_pts = max(4, int(math.ceil(min_len / max(step, 1e-300))))

        def straight_end(Q):  # points of Q's straight start stretch, or 0
            a = _line_prefix(Q, tol, rmax, line_rms, min_pts)
            if not a or len(Q) - 1 - a < min_pts:
                return 0
            # the window: the stretch and as much of the rest again (at least min_len). One arc over it (the
            # same smooth curve: an involute towards its tip is straight within the noise there too) against a
            # line up to j and an arc after it, at the j leaving the least squared residual (the longest prefix
            # overshoots into the curve by what the tolerance allows)
            e = min(len(Q) - 1, a + max(a, min_pts))
            one = _circle_sse(Q[:e + 1])

            def sse(j):  # a line on Q[0..j], an arc on Q[j..e]
                o, t = fit_line(Q[:j + 1])[0]
                return float(np.sum(((Q[:j + 1] - o) @ np.array([-t[1], t[0]])) ** 2)) + _circle_sse(Q[j:e + 1])

            stride = max(1, (a - min_pts) // 8)  # every stride-th j, then each j within a stride of the best
            best, arg = min((sse(j), j) for j in range(min_pts, a + 1, stride))
            near = range(max(min_pts, arg - stride + 1), min(a, arg + stride - 1) + 1)
            best, arg = min([(best, arg)] + [(sse(j), j) for j in near if j != arg])
            if one < SPLIT_RMS_RATIO ** 2 * best:
                return 0
            # and the curve after it bends enough that the stretch, were it the same curve, would have shown it
            cq, _ = fit_circle(Q[arg:min(len(Q) - 1, arg + max(arg, min_pts)) + 1])
            L = float(np.linalg.norm(np.diff(Q[:arg + 1], axis=0), axis=1).sum())
            if cq is None or cq[1] < SPLIT_MIN_RADIUS * tol:  # the extraction's own rounding is no evidence
                return 0
            return arg if L * L / (8 * cq[1]) >= SPLIT_SAGITTA * tol else 0

        out = []
        for r in runs:
            if r["kind"] != "free" or r.get("gear"):
                out.append(r)
                continue
            i0, i1 = r["idx"]
            head = tail = None
            a = straight_end(Pc[i0:i1 + 1])
            if a:
                prm, err = fit_line(Pc[i0:i0 + a + 1])
                head = {"kind": "line", "idx": (i0, i0 + a), "params": prm, "err": err, "split": "start"}
                i0 += a
            b = straight_end(Pc[i0:i1 + 1][::-1])
            if b:
                prm, err = fit_line(Pc[i1 - b:i1 + 1])
                tail = {"kind": "line", "idx": (i1 - b, i1), "params": prm, "err": err, "split": "end"}
                i1 -= b
            out += [q for q in (head, {**r, "idx": (i0, i1)}, tail) if q is not None]
        runs[:] = out


# ------------------------------------------------------------------------------------ junctions and edges


def _project(kind, prm, p):
    if kind == "line":
        o, t = prm
        return o + ((p - o) @ t) * t
    c, R = prm
    v = p - c
    return c + R * v / max(np.linalg.norm(v), 1e-300)


def _intersections(k1, p1, k2, p2):
    out = []
    if k1 == "line" and k2 == "line":
        (o1, t1), (o2, t2) = p1, p2
        den = t1[0] * t2[1] - t1[1] * t2[0]
        if abs(den) > 1e-9:
            s = ((o2 - o1)[0] * t2[1] - (o2 - o1)[1] * t2[0]) / den
            out.append(o1 + s * t1)
        return out
    if k1 == "arc" and k2 == "line":
        k1, p1, k2, p2 = k2, p2, k1, p1
    if k1 == "line":
        (o, t), (c, R) = p1, p2
        w = o - c
        b, cc = w @ t, w @ w - R * R
        disc = b * b - cc
        if disc >= 0:
            out += [o + (-b + sg * math.sqrt(disc)) * t for sg in (1, -1)]
        return out
    (c1, r1), (c2, r2) = p1, p2
    dv = c2 - c1
    dd = float(np.linalg.norm(dv))
    if dd < 1e-12 or dd > r1 + r2 or dd < abs(r1 - r2):
        return out
    a = (r1 * r1 - r2 * r2 + dd * dd) / (2 * dd)
    hh = math.sqrt(max(r1 * r1 - a * a, 0.0))
    m = c1 + a * dv / dd
    perp = np.array([-dv[1], dv[0]]) / dd
    return [m + hh * perp, m - hh * perp]


def junction(ra: dict, rb: dict, p: np.ndarray, tol: float) -> np.ndarray:
    """The shared end point of run ra and the next run rb near loop point p."""
    a_an, b_an = ra["kind"] != "free", rb["kind"] != "free"
    if a_an and b_an:
        xs = _intersections(ra["kind"], ra["params"], rb["kind"], rb["params"])
        if xs:
            x = min(xs, key=lambda q: np.linalg.norm(q - p))
            if np.linalg.norm(x - p) <= 4 * tol:
                return x
        return 0.5 * (_project(ra["kind"], ra["params"], p) + _project(rb["kind"], rb["params"], p))
    if a_an:
        return _project(ra["kind"], ra["params"], p)
    if b_an:
        return _project(rb["kind"], rb["params"], p)
    return p


def _free_points(Q: np.ndarray, J0: np.ndarray, J1: np.ndarray, tol: float, spacing: float) -> np.ndarray:
    """Smoothed points along a free run for B-spline interpolation, ends pinned to J0 / J1."""
    from scipy.interpolate import splev, splprep

    L = float(np.linalg.norm(np.diff(Q, axis=0), axis=1).sum())
    m = int(np.clip(round(L / spacing), 2, 40))
    if len(Q) >= 6:
        _, keep = np.unique(np.round(Q / 1e-9), axis=0, return_index=True)
        Qk = Q[np.sort(keep)]
        try:
            tck, _ = splprep([Qk[:, 0], Qk[:, 1]], s=len(Qk) * (tol / 3) ** 2, k=3)
            x, y = splev(np.linspace(0, 1, m + 1), tck)
            S = np.c_[x, y]
        except (ValueError, TypeError):
            S = Q[np.linspace(0, len(Q) - 1, m + 1).round().astype(int)]
    else:
        S = Q[np.linspace(0, len(Q) - 1, min(m, len(Q) - 1) + 1).round().astype(int)]
    S[0], S[-1] = J0, J1
    return S


def loop_wire(P: np.ndarray, runs: list[dict], tol: float, to3d, free_spacing: float):
    """OCP wire of one segmented loop; returns (wire, [edge kinds])."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeWire
    from OCP.GC import GC_MakeArcOfCircle, GC_MakeSegment
    from OCP.GeomAPI import GeomAPI_Interpolate
    from OCP.gp import gp_Ax2, gp_Circ, gp_Dir, gp_Pnt
    from OCP.collections import HArray1_gp_Pnt as TColgp_HArray1OfPnt

    n = len(P)
    Pc = np.r_[P, P[:1]]

    def pnt(q):
        return gp_Pnt(*map(float, to3d(q)))

    wm = BRepBuilderAPI_MakeWire()
    kinds = []
    if len(runs) == 1 and runs[0]["kind"] == "arc":  # one full circle
        c, R = runs[0]["params"]
        ax = to3d(c)
        circ = gp_Circ(gp_Ax2(gp_Pnt(*map(float, ax)), gp_Dir(*map(float, to3d.normal))), float(R))
        wm.Add(BRepBuilderAPI_MakeEdge(circ).Edge())
        return wm.Wire(), ["arc"]
    if all(r["kind"] == "free" for r in runs):
        runs = [{"kind": "free", "idx": (0, n // 2)}, {"kind": "free", "idx": (n // 2, n)}]
    J = [junction(runs[r - 1], runs[r], Pc[runs[r]["idx"][0]], tol) for r in range(len(runs))]
    for r, run in enumerate(runs):
        i0, i1 = run["idx"]
        J0, J1 = J[r], J[(r + 1) % len(runs)]
        if np.linalg.norm(J1 - J0) <= 1e-9:
            continue
        Q = Pc[i0:i1 + 1]
        if run["kind"] in ("line", "arc"):
            if run["kind"] == "line":
                mk = GC_MakeSegment(pnt(J0), pnt(J1))
            else:
                c, R = run["params"]
                q = Q[len(Q) // 2]
                M = c + R * (q - c) / max(np.linalg.norm(q - c), 1e-300)
                mk = GC_MakeArcOfCircle(pnt(J0), pnt(M), pnt(J1))
            if not mk.IsDone():  # (e.g. an arc's three points collinear): the retry at a coarser tolerance
                raise NodeError(f"reverse.prisms: could not make a {run['kind']} curve through its junctions")
            curve = mk.Value()
        else:
            S = Q.copy() if run.get("exact") else _free_points(Q, J0, J1, tol, free_spacing)
            S[0], S[-1] = J0, J1
            arr = TColgp_HArray1OfPnt(1, len(S))
            for k, q in enumerate(S):
                arr.SetValue(k + 1, pnt(q))
            ip = GeomAPI_Interpolate(arr, False, 1e-9)
            ip.Perform()
            if not ip.IsDone():
                raise NodeError("reverse.prisms: B-spline interpolation of a free-form run failed")
            curve = ip.Curve()
        e = BRepBuilderAPI_MakeEdge(curve)
        if not e.IsDone():
            raise NodeError(f"reverse.prisms: could not make a {run['kind']} edge")
        wm.Add(e.Edge())
        if not wm.IsDone():
            raise NodeError(f"reverse.prisms: a {run['kind']} edge does not connect to the wire (error {wm.Error()})")
        kinds.append("bspline" if run["kind"] == "free" else run["kind"])
    return wm.Wire(), kinds


class _To3D:
    def __init__(self, o, x, y, normal):
        self.o, self.x, self.y, self.normal = o, x, y, normal

    def __call__(self, q):
        return self.o + q[0] * self.x + q[1] * self.y


def shape_report(shape) -> dict:
    """faces by OCP surface type, BRepCheck validity, free edges, volume, area."""
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps
    from OCP.ShapeAnalysis import ShapeAnalysis_FreeBounds
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer

    types: dict[str, int] = {}
    faces = _faces_of(shape)
    for f in faces:
        t = _surface_type(f)
        types[t] = types.get(t, 0) + 1
    fb = ShapeAnalysis_FreeBounds(shape, 1e-7, False, False)
    free = 0
    for comp in (fb.GetClosedWires(), fb.GetOpenWires()):
        e = TopExp_Explorer(comp, TopAbs_EDGE)
        while e.More():
            free += 1
            e.Next()
    vp = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, vp)
    return {"n_faces": len(faces), "surface_types": dict(sorted(types.items())),
            "is_valid": bool(BRepCheck_Analyzer(shape).IsValid()), "free_edges": free, "volume": float(vp.Mass()),
            "area": _area(shape)}


def extrude_profile(outer: tuple, holes: list[tuple], tol: float, to3d, height: float, free_spacing: float):
    """Planar face from the outer and hole loops (each (P, runs)), extruded by ``height`` along to3d.normal;
    extruded B-spline faces converted to B-spline surfaces. Returns (solid, edge kinds)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.BRepPrimAPI import BRepPrimAPI_MakePrism
    from OCP.ShapeCustom import ShapeCustom
    from OCP.ShapeFix import ShapeFix_Shape
    from OCP.gp import gp_Ax3, gp_Dir, gp_Pln, gp_Pnt, gp_Vec

    kinds: list[str] = []
    wo, k = loop_wire(*outer, tol, to3d, free_spacing)
    kinds += k
    pln = gp_Pln(gp_Ax3(gp_Pnt(*map(float, to3d.o)), gp_Dir(*map(float, to3d.normal)), gp_Dir(*map(float, to3d.x))))
    fm = BRepBuilderAPI_MakeFace(pln, wo, True)
    if not fm.IsDone():
        raise NodeError("reverse.prisms: the outer profile wire gives no face")
    for h in holes:
        wh, k = loop_wire(*h, tol, to3d, free_spacing)
        kinds += k
        fm.Add(wh)
    face = fm.Face()
    fix = ShapeFix_Shape(face)  # wire orientations (outer counter-clockwise, holes clockwise about the normal)
    fix.Perform()
    face = fix.Shape()
    solid = BRepPrimAPI_MakePrism(face, gp_Vec(*map(float, to3d.normal * height))).Shape()
    solid = ShapeCustom.ConvertToBSpline_s(solid, True, False, False, False)
    return solid, kinds


# ------------------------------------------------------------------------------------ the node


def _first_solid(shape):
    from OCP.TopAbs import TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    exp = TopExp_Explorer(shape, TopAbs_SOLID)
    return TopoDS.Solid(exp.Current()) if exp.More() else None


AXIS_MIN_SHARE = 0.5  # below this share of normals along / across the best axis a part is not tried at all


def part_axis_and_caps(N, A, C, *, tol, cap_cos, side_sin):
    """(axis d, info, why-not or None): the prism axis and the two cap heights (area-weighted medians of the
    heights of the triangles facing up / down)."""
    d, share = prism_axis(N, A, cap_cos, side_sin)
    info = {"prism": False, "axis_share": round(share, 4)}
    if d is None or share < AXIS_MIN_SHARE:
        return d, info, (f"{100 * share:.1f} % of its area has normals along or across one axis "
                         f"(at least {100 * AXIS_MIN_SHARE:.0f} % to try it)")
    c, h = N @ d, C @ d
    top, bot = c >= cap_cos, c <= -cap_cos
    if not top.any() or not bot.any():
        return d, info, "no cap on one side"
    ht, hb = _wmedian(h[top], A[top]), _wmedian(h[bot], A[bot])
    for _ in range(2):  # refine the axis from the cap planes (points, not normals: noisy normals tilt it)
        ns, ws = [], []
        for sel, h0, sg in ((top, ht, 1.0), (bot, hb, -1.0)):
            m = sel & (np.abs(h - h0) <= 3 * tol)
            if m.sum() < 3:
                continue
            w = A[m] / A[m].sum()
            o = w @ C[m]
            _, _, vt = np.linalg.svd((C[m] - o) * np.sqrt(w)[:, None], full_matrices=False)
            nn = vt[2] if vt[2] @ d > 0 else -vt[2]
            ns.append(nn * A[m].sum())
        if not ns:
            break
        d = np.sum(ns, 0)
        d /= np.linalg.norm(d)
        c, h = N @ d, C @ d
        top, bot = c >= cap_cos, c <= -cap_cos
        if not top.any() or not bot.any():
            return d, info, "no cap on one side"
        ht, hb = _wmedian(h[top], A[top]), _wmedian(h[bot], A[bot])
    info.update(axis=[round(float(v), 6) for v in d], heights=[hb, ht])
    if ht - hb <= 4 * tol:
        return d, info, "its caps are less than 4 tolerances apart"
    return d, info, None


@node("reverse.prisms", version="8", requires=("build123d",))
def prisms(
    mesh: Mesh,
    primitives: Primitives | None = None,
    samples: SurfaceSamples | None = None,
    *,
    pixel: Annotated[float, Field(gt=0, lt=0.05, description="raster pixel of the mid-height slice, share of the mesh's bbox diagonal")] = 1 / 2000,
    tolerance: Annotated[float | None, Field(gt=0, description="max profile fit error of a line or arc, scene units; None: per part, max(1.5 pixels, 2x the median distance of its side to its profile); the prism test's band is 3x max(2.5 pixels, 0.15x the median mesh edge) + 2 pixels either way")] = None,
    cap_cos: Annotated[float, Field(gt=0.5, lt=1, description="a normal is along the axis (cap) when |n·d| >= this")] = 0.9,
    side_sin: Annotated[float, Field(gt=0, lt=0.5, description="a normal is across the axis (side) when |n·d| <= this")] = 0.3,
    min_share: Annotated[float, Field(gt=0.5, le=1, description="share of its area a prism must have on its side (on its profile, between the caps) or its caps (at the two heights, inside the profile); the bridge's TSDF gears: 0.90-0.94 (rounded edges)")] = 0.8,
    min_arc_span_deg: Annotated[float, Field(gt=0, le=360, description="an arc not concentric with another is kept when it spans at least this (deg); shorter ones are free-form")] = 60.0,
) -> BRep:
    """Rebuild prismatic parts as closed solids: profile from the mesh's mid-height slice, lines / arcs / B-splines, extruded.

    Parts that are not prisms: when ``primitives`` and ``samples`` (reverse.primitives on the same surface) are
    given, the primitives lying on those parts go through reverse.brep's General Fuse path (``info["fallback"]``);
    otherwise they are only reported.

    info: method "prisms", parts [{part, name, prism, why (not a prism), axis, heights, loops, edges (by
    kind), surface_types, is_valid, closed, volume, area, profile_noise (half the median gap between the lower and
    the upper slices' median profiles), pattern (a folded rotational symmetry: order, centre,
    rotation_match, scatter, unique, noise, side_share (unfolded, folded), rejected (why the fold was not taken); absent
    when none), gears (per loop rebuilt as a gear's outline: loop,
    teeth, centre, phase, tip / root / base radii, median and 0.9-quantile error, differing teeth, standard: the
    ISO gear tried (module mm, offset, rms_ratio, q90_error, why when not taken)), not_gears
    (per folded loop that was not: loop, why)}], n_parts, n_prisms, is_solid (every part a valid
    closed solid), is_valid, n_faces, surface_types, free_edges, area, pixel, tolerance.
    """
    V, F = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
    if len(F) == 0 or len(V) < 3:
        raise InputError("reverse.prisms: input 'mesh' has no triangles")
    if not np.isfinite(V).all():
        raise InputError(f"reverse.prisms: input 'mesh' has {int((~np.isfinite(V)).any(1).sum())} non-finite vertices")
    diag = _diag(V)
    if diag <= 0:
        raise InputError("reverse.prisms: input 'mesh' is degenerate (zero-size bounding box)")
    mm_per_unit = UNIT_TO_MM.get(mesh.units)  # standard gear modules are in mm (None: units unknown, no standards)
    T = V[F]
    N, A = _tri_normals(T)
    if A.sum() <= 0:
        raise InputError("reverse.prisms: input 'mesh' has zero area")
    px = pixel * diag
    medge = float(np.median(np.linalg.norm(T[:, 1] - T[:, 0], axis=1)))
    tol = tolerance if tolerance is not None else max(2.5 * px, 0.15 * medge)
    groups = part_groups(mesh)
    face_label = np.empty(len(F), np.int64)
    for lab, _, fi in groups:
        face_label[fi] = lab
    import build123d as bd
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    comp, builder = TopoDS_Compound(), BRep_Builder()
    builder.MakeCompound(comp)
    parts = []
    n_solids = 0
    for gi, (lab, name, fi) in enumerate(groups):
        progress(gi, len(groups), f"part {name}")
        if A[fi].sum() < 1e-6 * A.sum():
            continue
        d, info, why = part_axis_and_caps(N[fi], A[fi], T[fi].mean(1), tol=tol, cap_cos=cap_cos, side_sin=side_sin)
        info = {"part": int(lab), "name": name, **info}
        parts.append(info)
        if why is not None:
            info["why"] = why
            continue
        hb, ht = info["heights"]
        hm = 0.5 * (hb + ht)
        seg, tri = slice_segments(V, F, d, hm)
        x, y, _ = _frame(d)
        seg2 = np.stack([seg @ x, seg @ y], -1)
        mine = face_label[tri] == lab
        if not mine.any():
            info["why"] = "its mid-height slice is empty"
            continue
        P2 = seg2[mine].reshape(-1, 2)
        lo, hi = P2.min(0) - 6 * px, P2.max(0) + 6 * px
        pxp = max(px, float((hi - lo).max()) / MAX_PIXELS)
        dband = max(4 * pxp, DENOISE_BAND * tol)
        f_mid = slice_field(V, F, N, d, x, y, hm, face_label, lab, lo, hi, pxp, clip=dband)
        field = np.clip(f_mid, -4 * pxp, 4 * pxp)
        loops = field_loops(field, lo, pxp)
        nested = nest_loops(loops, min_area=(10 * pxp) ** 2)
        if not nested:
            info["why"] = "no closed profile loop at mid-height"
            continue
        noise = math.nan
        if PROFILE_SLICES > 1:  # the profile: the median field over slices at several heights (denoised)
            hs = hb + (ht - hb) * np.linspace(*PROFILE_SPAN, PROFILE_SLICES)
            fmed, noise = median_field(V, F, N, d, x, y, hs, face_label, lab, lo, hi, pxp, dband, f_mid)
            nested = nest_loops(field_loops(fmed, lo, pxp), min_area=(10 * pxp) ** 2) or nested
            info["profile_noise"] = round(noise, 5)
        # a prism's surface is its side (on the profile, between the caps) and its caps (at the two heights,
        # inside the profile): the share of the part's area that is either
        Cp = T[fi].mean(1)
        cu, cv, ch = Cp @ x, Cp @ y, Cp @ d
        band = 3 * tol + 2 * pxp

        def side_fit(nested):
            """(distance of each triangle centroid to the profile, on the side?, fit tolerance). The tolerance
            follows the surface's own scatter about its profile: 2x the side's median distance to it (CAD
            tessellation 0.02 mm, the bridge's TSDF gears 0.18-0.21 mm), at least 1.5 pixels."""
            allp = np.concatenate([L for o_, hs in nested for L in [o_, *hs]])
            dprof = cKDTree(allp).query(np.c_[cu, cv])[0]
            on_side = (dprof <= band) & (ch >= hb - band) & (ch <= ht + band)
            if tolerance is not None:
                return dprof, on_side, tolerance
            return dprof, on_side, max(1.5 * pxp, 2 * float(np.median(dprof[on_side])) if on_side.any() else tol)

        dprof, on_side, ftol = side_fit(nested)
        side_tol = ftol  # the surface's own scatter about its profile (the unfolded rule)
        if FOLD_PATTERNS and PROFILE_SLICES > 1:  # a circular pattern's repeats averaged: their scatter / sqrt(n)
            # is the noise left. A turn by one period must map the outline onto itself within the fit tolerance
            ffold, pattern = fold_profile(fmed, lo, pxp, nested, dband, max_mismatch=ftol)
            if pattern is not None:
                folded = nest_loops(field_loops(ffold, lo, pxp), min_area=(10 * pxp) ** 2) or nested
                fit_f = side_fit(folded)
                # the folded profile must stay on the part's side: a fold about a wrong centre smears the outline
                # (the held-out bridge gearbox's ring: centre 0.84 mm off, 0.93 of its area on the side -> 0.71)
                share = (float(A[fi][on_side].sum()), float(A[fi][fit_f[1]].sum()))
                pattern = {**pattern, "side_share": [round(v / float(A[fi].sum()), 4) for v in share]}
                info["pattern"] = {k: round(v, 5) if isinstance(v, float) else v for k, v in pattern.items()}
                if share[1] < (1 - FOLD_SIDE_LOSS) * share[0]:
                    info["pattern"]["rejected"] = (f"the folded profile leaves {pattern['side_share'][1]:.3f} of the "
                                                   f"area on the side, against {pattern['side_share'][0]:.3f} unfolded")
                else:
                    nested = folded
                    noise = min(noise, pattern["noise"])
                    dprof, on_side, ftol = fit_f
                    side_tol = ftol
                    if tolerance is None:
                        ftol = max(1.5 * pxp, FOLDED_TOLERANCE * ftol)
        line_rms = max(LINE_RMS_NOISE * noise, LINE_RMS_FLOOR * pxp) if np.isfinite(noise) else math.inf
        info["line_rms"] = line_rms
        info["fit_tolerance"] = ftol
        ii = np.clip(np.round((cv - lo[1]) / pxp - 0.5).astype(np.int64), 0, field.shape[0] - 1)
        jj = np.clip(np.round((cu - lo[0]) / pxp - 0.5).astype(np.int64), 0, field.shape[1] - 1)
        on_cap = ((np.abs(ch - hb) <= band) | (np.abs(ch - ht) <= band)) & (field[ii, jj] > -3.5 * pxp)
        prof_share = float(A[fi][on_side | on_cap].sum() / A[fi].sum())
        info["explained_share"] = round(prof_share, 4)
        if prof_share < min_share:
            info["why"] = (f"{100 * prof_share:.1f} % of its area lies on the extrusion of its profile "
                           f"between its two caps (at least {100 * min_share:.0f} % needed): not one prism")
            continue
        to3d = _To3D(hb * d, x, y, d)
        info.update(prism=True)
        teeth = {}  # (profile, loop) -> the loop rebuilt as a gear's outline
        if GEAR_TEETH and "pattern" in info and "rejected" not in info["pattern"]:
            for g_, (outer, holes) in enumerate(nested):
                for l_, L in enumerate([outer, *holes]):
                    # the outline must explain the loop within the surface's own scatter about it: the extraction
                    # rounds a gear's corners (the bridge's TSDF: by ~0.5 mm), which the model keeps sharp
                    fitted, why_not = fit_teeth(L, info["pattern"]["centre"], info["pattern"]["order"], side_tol)
                    if fitted is not None:
                        standard = {}
                        if GEAR_STANDARDS and mm_per_unit is not None:  # a hole's teeth point inwards: a ring
                            snapped, standard = fit_standard(L, fitted, side_tol, internal=l_ > 0, mm_per_unit=mm_per_unit)
                            fitted = snapped or fitted
                        teeth[g_, l_] = outline_runs(fitted, L)
                        info.setdefault("gears", []).append({"loop": l_, **fitted.info(), **({"standard": standard} if standard else {})})
                    elif not why_not.startswith("depth"):
                        info.setdefault("not_gears", []).append({"loop": l_, "why": why_not})
        failures = []
        # a noisy profile can give self-touching wires: retry coarser; a gear outline that builds no valid solid at
        # any tolerance gives way to the segmentation of its loop
        attempts = [(f_, True) for f_ in TOL_RETRIES] * bool(teeth) + [(f_, False) for f_ in TOL_RETRIES]
        for factor, with_teeth in attempts:
            t_ = ftol * factor
            # a gear's loop is its fitted outline (copies: anchor_arcs writes into runs); the others are segmented
            segd = [[(teeth[g_, l_][0], [dict(r) for r in teeth[g_, l_][1]]) if with_teeth and (g_, l_) in teeth
                     else segment_loop(L, t_, 4 * t_, 50 * diag, line_rms * factor) for l_, L in enumerate([outer, *holes])]
                    for g_, (outer, holes) in enumerate(nested)]
            anchor_arcs([lr for grp in segd for lr in grp], t_, np.deg2rad(min_arc_span_deg),
                        line_rms * factor if CONCENTRIC_LINES else math.inf)
            if SPLIT_LINE_ENDS and np.isfinite(noise) and noise <= SPLIT_MAX_NOISE * t_:
                split_line_ends([lr for grp in segd for lr in grp], t_, 4 * t_, 50 * diag, line_rms * factor)
            edges: dict[str, int] = {}
            solids = []
            try:
                for grp in segd:
                    solid, kinds = extrude_profile(grp[0], grp[1:], t_, to3d, ht - hb, 40 * pxp)
                    for k in kinds:
                        edges[k] = edges.get(k, 0) + 1
                    solids.append(solid)
            except (NodeError, RuntimeError) as exc:
                failures.append(f"tolerance x{factor:g}{' (gear outlines)' if with_teeth else ''}: {exc}")
                continue
            reps = [shape_report(s_) for s_ in solids]
            # the solid is the extrusion of the profile: its volume is the loops' area times the height (a wire
            # that cuts across itself can give a valid solid of another shape)
            want = [(abs(_signed_area(grp[0][0])) - sum(abs(_signed_area(h[0])) for h in grp[1:])) * (ht - hb) for grp in segd]
            off = max(abs(r["volume"] / max(w, 1e-300) - 1) for r, w in zip(reps, want))
            ok = all(r["is_valid"] for r in reps) and off <= MAX_VOLUME_OFF
            if ok or (factor, with_teeth) == attempts[-1]:
                break
            failures.append(f"tolerance x{factor:g}{' (gear outlines)' if with_teeth else ''}: " + ("BRepCheck invalid" if not all(r["is_valid"] for r in reps) else
                                                          f"volume {100 * off:.1f} % off the profile's"))
        else:
            info.update(built=False, why="building the extrusion failed: " + "; ".join(failures))
            continue
        info.update(loops=sum(len(g) for g in segd), tolerance_factor=factor, retries=failures)
        if teeth and not with_teeth:
            info["not_gears"] = info.get("not_gears", []) + [{"loop": g_["loop"], "why": "its solid failed"} for g_ in info.pop("gears")]
        rep = {"n_faces": 0, "surface_types": {}, "is_valid": True, "free_edges": 0, "volume": 0.0, "area": 0.0}
        for s_, r in zip(solids, reps):
            rep["n_faces"] += r["n_faces"]
            for k, v in r["surface_types"].items():
                rep["surface_types"][k] = rep["surface_types"].get(k, 0) + v
            rep["is_valid"] &= r["is_valid"]
            rep["free_edges"] += r["free_edges"]
            rep["volume"] += r["volume"]
            rep["area"] += r["area"]
            builder.Add(comp, s_)
            n_solids += 1
        info.update(built=True, edges=dict(sorted(edges.items())), **rep,
                    closed=bool(rep["free_edges"] == 0 and all(_first_solid(s_) is not None for s_ in solids)))
    progress(len(groups), len(groups), "done")
    built = [p for p in parts if p.get("built")]
    rest = [p for p in parts if not p.get("built")]
    fallback = None
    if rest and primitives is not None and samples is not None and primitives.items:
        fallback = _fallback_brep(primitives, samples, {p["part"] for p in rest}, len(groups) > 1 and len(np.unique(mesh.face_part)) > 1)
        if fallback.get("shape") is not None:
            builder.Add(comp, fallback.pop("shape"))
    if n_solids == 0 and not (fallback and fallback.get("n_faces")):
        raise NodeError("reverse.prisms: no part is a prism" + (" and reverse.brep on the primitives gave nothing" if fallback else
                        " (give it primitives and samples for the reverse.brep fallback)") + ": "
                        + "; ".join(f"{p['name']}: {p.get('why')}" for p in parts))
    total = shape_report(comp)
    info = {"method": "prisms", "parts": parts, "n_parts": len(parts), "n_prisms": len(built), "n_solids": n_solids,
            "is_solid": bool(not rest and all(p["is_valid"] and p["closed"] for p in built)),
            **total, "face_types": total["surface_types"], "pixel": px, "tolerance": tol,
            "why_not_solid": "; ".join(f"{p['name']}: {p.get('why')}" for p in rest), "fallback": fallback}
    info["is_valid"] = bool(all(p["is_valid"] for p in built) and (fallback is None or fallback.get("is_valid", True)))
    return BRep(bd.Shape.cast(comp), info)


def _fallback_brep(primitives: Primitives, samples: SurfaceSamples, labels: set, by_part: bool) -> dict:
    """reverse.brep (General Fuse path) on the primitives of the parts that are not prisms (most of whose inliers
    carry one of ``labels`` as part id; all primitives when the mesh has no part ids); {shape, info keys} or why not."""
    P = len(samples.points)
    items = []
    for it in primitives.items:
        idx = np.asarray(it["inliers"], np.int64)
        if len(idx) < 3 or idx.min() < 0 or idx.max() >= P:
            raise InputError(f"reverse.prisms: input 'primitives' has inliers outside the {P} samples")
        if not by_part or np.isin(np.bincount(samples.part_id[idx]).argmax(), list(labels)):
            items.append(it)
    if not items:
        return {"n_primitives": 0, "why": "no primitive lies on the parts that are not prisms"}
    try:
        b = reverse_brep(Primitives(items, primitives.n_points, []), samples, cells=False)
    except (NodeError, InputError) as exc:
        return {"n_primitives": len(items), "why": f"reverse.brep failed: {exc}"[:300]}
    i = b.info
    return {"shape": b.shape.wrapped, "n_primitives": len(items), "n_faces": i.get("n_faces"), "is_solid": i.get("is_solid"),
            "is_valid": i.get("is_valid"), "free_edges": i.get("free_edges"), "method": i.get("method")}
