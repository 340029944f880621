"""Public textured glTF sample models (issue 23): the Cesium Milk Truck and the Khronos Duck
(tests/data/assets, attribution in LICENSE.md there) load with their texture and render in colour through
``render.mesh`` and through the Gaussians (sample.poisson_disk -> gaussians.from_samples -> render.gaussians).

References are independent of the code under test: the texture pixels are decoded straight from the GLB's
binary chunk with PIL; the mesh render is checked against a numpy ray-triangle intersection of each pixel's
centre ray with the face the renderer reports, looked up bilinearly in the texture; the Gaussians against
the unlit mesh render (masked PSNR) and against the same Gaussians without colour."""

import io
import json
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from splatbridge.nodes.cameras.orbit import orbit
from splatbridge.nodes.evaluate.image_metrics import images
from splatbridge.nodes.gaussians.initialize import from_samples
from splatbridge.nodes.mesh.io import MeshReadWarning, load
from splatbridge.nodes.mesh.texture import bilinear, mip_pyramid
from splatbridge.nodes.render.mesh_render import render_mesh
from splatbridge.nodes.render.nodes import render_gaussians
from splatbridge.nodes.sample.poisson import poisson_disk

ASSETS = Path(__file__).resolve().parents[2] / "data/assets"
# name: (file, triangles, texture (H, W), parts, textured parts, masked PSNR floor of the initial Gaussians)
# PSNR floors: measured 4 views at 64², 6000 samples (truck 13.6 dB, duck 22.4 dB) minus ~1.2 dB; the
# benchmark figures (32 views at 128², 20 000 samples) are in benchmarks/results/fit.md ("Textured assets").
CASES = {"truck": ("CesiumMilkTruck.glb", 3624, (2048, 2048), 5, 3, 12.4),
         "duck": ("Duck.glb", 4212, (512, 512), 1, 1, 21.2)}
_LOADED: dict = {}


def _load(name):
    """mesh.load once per asset and test session (the truck's 2048² JPEG takes seconds to decode)."""
    if name not in _LOADED:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MeshReadWarning)
            _LOADED[name] = load(path=str(ASSETS / CASES[name][0]))
    return _LOADED[name]


def _glb_images(path: Path) -> list[np.ndarray]:
    """The GLB's images decoded from its BIN chunk (glTF 2.0 §4.4), independent of trimesh and mesh.load."""
    b = path.read_bytes()
    n = struct.unpack_from("<I", b, 12)[0]
    doc = json.loads(b[20:20 + n])
    bin0 = 20 + n + 8
    out = []
    for im in doc["images"]:
        view = doc["bufferViews"][im["bufferView"]]
        start = bin0 + view.get("byteOffset", 0)
        out.append(np.asarray(Image.open(io.BytesIO(b[start:start + view["byteLength"]])).convert("RGB")))
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_sample_asset_loads_with_its_texture(name):
    file, n_tri, hw, n_parts, n_textured, _ = CASES[name]
    m = _load(name)
    assert len(m.faces) == n_tri and m.textured and len(m.part_names) == n_parts
    assert sum(t >= 0 for t in m.part_textures) == n_textured
    assert m.vertex_uvs is not None and m.vertex_uvs.shape == (len(m.vertices), 2)
    ref = _glb_images(ASSETS / file)
    used = {m.part_textures[p] for p in range(n_parts) if m.part_textures[p] >= 0}
    assert len(used) == 1 and m.textures[0].shape[:2] == hw
    # the texture is the GLB's image, pixel for pixel (JPEG / PNG decoded by PIL), opaque; a texture without
    # baseColorFactor (the duck) keeps the glTF default factor 1, not trimesh's grey
    assert all(m.part_colors[p] == [1.0, 1.0, 1.0] for p in range(n_parts) if m.part_textures[p] >= 0)
    assert any(np.array_equal(m.textures[0][..., :3], r) for r in ref)
    assert (m.textures[0][..., 3] == 255).all()


def _ray_face_uv(mesh, cams, c, face):
    """(N, 2) UVs where pixel-centre rays of camera c hit ``face`` (N,) (ids of hit pixels), Möller-Trumbore."""
    H, W = cams.height, cams.width
    R, t = cams.w2c[c, :3, :3], cams.w2c[c, :3, 3]
    eye = -R.T @ t
    yy, xx = np.nonzero(face >= 0)
    d = np.stack([(xx + 0.5 - cams.cx[c]) / cams.fx[c], (yy + 0.5 - cams.cy[c]) / cams.fy[c], np.ones(len(xx))], 1) @ R
    f = mesh.faces[face[yy, xx]]
    p0, p1, p2 = (mesh.vertices[f[:, k]].astype(np.float64) for k in range(3))
    e1, e2 = p1 - p0, p2 - p0
    pv = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    s = eye - p0
    u = np.einsum("ij,ij->i", s, pv) / det
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) / det
    bary = np.stack([1 - u - v, u, v], 1)
    return np.einsum("ni,nij->nj", bary, mesh.vertex_uvs[f].astype(np.float64)), (yy, xx)


@pytest.mark.parametrize("name", list(CASES))
def test_sample_asset_renders_in_colour_through_render_mesh(name):
    """Unlit render.mesh (one ray per pixel): textured pixels are the texture at the ray's hit UV."""
    m = _load(name)
    cams = orbit(m, n_views=2, width=64, height=64)
    rs = render_mesh(m, cams, light="none")
    tex = mip_pyramid(m.textures[0])[0]
    errs, chroma = [], []
    for c in range(len(cams)):
        face = rs.extras["face_id"][c].astype(np.int64)
        face = np.where((face >= 0) & (np.asarray(m.part_textures)[m.face_part[np.maximum(face, 0)]] >= 0), face, -1)
        uv, (yy, xx) = _ray_face_uv(m, cams, c, face)
        want = bilinear(tex, uv)[:, :3]
        got = rs.rgb[c][yy, xx]
        errs.append(np.abs(got - want).max(1))
        chroma.append(got.max(1) - got.min(1))
    err, chroma = np.concatenate(errs), np.concatenate(chroma)
    assert len(err) > 1000
    # the renderer reads the mip level of the pixel footprint, the reference level 0: they agree where the
    # texture is smooth over a pixel (the truck's 2048² atlas is minified ~8× at 64², the duck's 512² is not)
    assert np.median(err) < 0.01 and np.percentile(err, 75) < 0.08, np.percentile(err, [50, 75, 90])
    assert np.percentile(chroma, 90) > 0.25  # in colour: a tenth of the pixels are strongly saturated


@pytest.mark.parametrize("name", list(CASES))
def test_sample_asset_gaussians_render_in_colour(name):
    """Initial Gaussians against the unlit mesh render: masked PSNR above the recorded floor, far above
    the same Gaussians without colour, and the same mean colour."""
    m = _load(name)
    cams = orbit(m, n_views=4, width=64, height=64)
    target = render_mesh(m, cams, light="none", supersample=2)
    s = poisson_disk(m, n=6000, seed=0)
    assert s.colors is not None
    pred = render_gaussians(from_samples(s, sh_degree=0), cams)
    grey = type(s)(s.points, s.normals, s.part_id, s.face_id, s.spacing, None, s.part_names, s.units, s.frame)
    pg = render_gaussians(from_samples(grey, sh_degree=0), cams)
    psnr = images(pred, target, mask=True).values["psnr_masked"]
    psnr_grey = images(pg, target, mask=True).values["psnr_masked"]
    assert psnr >= CASES[name][5], psnr
    assert psnr > psnr_grey + 3.0, (psnr, psnr_grey)  # truck: 13.6 vs 8.8 dB
    mask = target.alpha >= 0.5
    assert np.abs(pred.rgb[mask].mean(0) - target.rgb[mask].mean(0)).max() < 0.04
    # the start of graphs/textured_asset.yaml: the antialiased rasteriser does not dilate the splats' outline
    # by the 0.3 px² low-pass, so fewer pixels outside the mesh's silhouette turn opaque and PSNR rises
    # (measured: truck 13.60 -> 14.65 dB, 766 -> 601 px; duck 22.40 -> 22.75 dB, 712 -> 467 px)
    aa = render_gaussians(from_samples(s, sh_degree=0), cams, antialiased=True)
    assert images(aa, target, mask=True).values["psnr_masked"] > psnr + 0.2
    spill, spill_aa = (int(((r.alpha > 0.5) & ~mask).sum()) for r in (pred, aa))
    assert spill_aa < 0.85 * spill, (spill, spill_aa)
