"""What a mesh file says about appearance beyond geometry: texture images (decoded to RGBA 8-bit),
texture / material files it names (to find missing ones before trimesh drops them without a word), and
material features the pipeline does not use (listed, never silently dropped)."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import unquote

import numpy as np

from splatbridge import InputError

# glTF material entries that mean more than a base colour (what the renderer and the Gaussians ignore)
GLTF_MATERIAL_FEATURES = ("normalTexture", "occlusionTexture", "emissiveTexture")
# MTL statements for maps other than the diffuse one
MTL_MAP_FEATURES = ("map_bump", "bump", "norm", "map_ks", "map_ns", "map_d", "map_ka", "disp", "decal", "refl",
                    "map_pr", "map_pm", "map_ps", "map_ke")


def image_rgba(img, where: str, notes: list[str]) -> np.ndarray:
    """(H, W, 4) uint8 RGBA of a PIL image. 16-bit and float images are rounded to 8 bits (a note says
    so); grey, grey+alpha, palette and RGB images get alpha 255 as usual."""
    mode = img.mode
    if mode in ("I;16", "I;16B", "I;16L", "I", "F"):
        a = np.asarray(img, np.float64)
        peak = 1.0 if mode == "F" else 65535.0
        g = np.clip(np.round(a / peak * 255.0), 0, 255).astype(np.uint8)
        notes.append(f"{where}: {mode} texture ({img.size[0]}x{img.size[1]}) rounded to 8 bits per channel")
        return np.dstack([g, g, g, np.full_like(g, 255)])
    if mode not in ("RGBA", "RGB", "L", "LA", "P", "PA", "1", "CMYK", "YCbCr", "RGBX"):
        notes.append(f"{where}: texture mode {mode} converted to RGBA")
    return np.asarray(img.convert("RGBA"), np.uint8).copy()


def _gltf_uris(js: dict) -> list[str]:
    return [im["uri"] for im in js.get("images", []) if isinstance(im, dict) and "uri" in im
            and not str(im["uri"]).startswith("data:")]


def _mtl_entries(path: Path) -> tuple[list[Path], dict[str, dict[str, str]]]:
    """(material library paths an OBJ names, {material: {statement (lower case): rest of line}})."""
    libs, mats = [], {}
    try:
        with open(path, "rb") as fh:
            for ln in fh:
                if ln.startswith(b"mtllib"):
                    libs.append(path.parent / ln[6:].strip().decode("utf-8", "replace"))
    except OSError:
        return [], {}
    for lib in libs:
        if not lib.is_file():
            continue
        cur = None
        for ln in lib.read_text(errors="replace").splitlines():
            words = ln.split("#")[0].strip().split(None, 1)
            if not words:
                continue
            key = words[0].lower()
            rest = words[1].strip() if len(words) > 1 else ""
            if key == "newmtl":
                cur = rest
                mats[cur] = {}
            elif cur is not None:
                mats[cur][key] = rest
    return libs, mats


def _map_file(rest: str) -> str:
    """The file name of an MTL map statement (options such as ``-s 1 1 1`` come first)."""
    words = rest.split()
    return words[-1] if words else ""


def missing_texture_files(path: Path) -> list[str]:
    """Texture images and material libraries ``path`` names that do not exist (relative to it)."""
    ext = path.suffix.lower()
    missing = []
    if ext in (".gltf", ".glb"):
        from .io import _glb_json

        js = _glb_json(path) or {}
        missing += [u for u in _gltf_uris(js) if not (path.parent / unquote(u)).is_file()]
        missing += [b["uri"] for b in js.get("buffers", []) if isinstance(b, dict) and "uri" in b
                    and not str(b["uri"]).startswith("data:") and not (path.parent / unquote(b["uri"])).is_file()]
    elif ext == ".obj":
        libs, mats = _mtl_entries(path)
        missing += [str(lib.name) for lib in libs if not lib.is_file()]
        for lib in libs:
            for m in mats.values():
                f = _map_file(m.get("map_kd", ""))
                if f and not (lib.parent / f).is_file():
                    missing.append(f)
    return sorted(set(missing))


def gltf_unsupported(js: dict) -> dict[str, list[str]]:
    """{node name: [material features of its primitives that are not a base colour]} of a glTF JSON."""
    out: dict[str, list[str]] = {}
    materials = js.get("materials", [])
    meshes = js.get("meshes", [])
    for k, nd in enumerate(js.get("nodes", [])):
        if not isinstance(nd, dict) or "mesh" not in nd:
            continue
        feats: list[str] = []
        try:
            prims = meshes[nd["mesh"]]["primitives"]
        except (IndexError, KeyError, TypeError):
            continue
        for prim in prims:
            mi = prim.get("material")
            if mi is None or not 0 <= mi < len(materials):
                continue
            mat = materials[mi]
            pbr = mat.get("pbrMetallicRoughness", {}) or {}
            feats += [f for f in GLTF_MATERIAL_FEATURES if f in mat]
            if "metallicRoughnessTexture" in pbr:
                feats.append("metallicRoughnessTexture")
            if any(float(c) != 0.0 for c in mat.get("emissiveFactor", [])):
                feats.append("emissiveFactor")
            if mat.get("alphaMode", "OPAQUE") != "OPAQUE":
                feats.append(f"alphaMode {mat['alphaMode']}")
            base = pbr.get("baseColorTexture") or {}
            if base.get("texCoord", 0) != 0:
                feats.append(f"baseColorTexture.texCoord {base['texCoord']}")
            feats += [f"extension {e}" for e in {**(mat.get("extensions") or {}), **(base.get("extensions") or {})}]
            if len(prims) > 1 and prim.get("mode", 4) != 4:
                feats.append(f"primitive mode {prim.get('mode')}")
        if feats:
            out[nd.get("name", f"node{k}")] = sorted(set(feats))
    return out


def mtl_unsupported(path: Path) -> dict[str, list[str]]:
    """{material name: [MTL maps other than map_Kd]} of the libraries an OBJ names."""
    _, mats = _mtl_entries(path)
    out = {}
    for name, m in mats.items():
        feats = [k for k in m if k in MTL_MAP_FEATURES]
        if feats:
            out[name] = sorted(feats)
    return out


def check_texture(texture: np.ndarray, where: str) -> np.ndarray:
    """(H, W, 4) uint8; InputError naming ``where`` otherwise."""
    t = np.asarray(texture)
    if t.ndim != 3 or t.shape[2] != 4 or t.dtype != np.uint8:
        raise InputError(f"{where}: texture must be (H, W, 4) uint8, got {t.shape} {t.dtype}")
    return t
