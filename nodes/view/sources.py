"""Paths -> scenes for `splatbridge view`: a run dir (graph outputs from ``outputs/<node>/``, the other nodes of
``run.json`` from the cache by their key), an artifact folder, or one file another tool may have written
(3DGS or mesh PLY, GLB/glTF, STEP, transforms.json). Fast readers where the generic ones are slow."""

from __future__ import annotations

import atexit
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from splatbridge import InputError

from .layers import brep_items, Context, frustum_items, layer_for
from .scene import FILE_KINDS, MAX_IMAGE_PX, STARTUP_PRIORITY, Item, Layer, Scene, bbox_of, Lazy, safe_name, union_bbox

def _read_step(path: Path):
    """A STEP file's shape as a TopoDS_Shape, with OCP only (build123d takes seconds to import)."""
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.STEPControl import STEPControl_Reader

    if not path.exists() or path.stat().st_size == 0:
        raise InputError(f"{path}: {'empty' if path.exists() else 'no such'} STEP file")
    r = STEPControl_Reader()
    if r.ReadFile(str(path)) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError(f"{path}: not a readable STEP file")
    if r.TransferRoots() == 0 or r.OneShape().IsNull():
        raise InputError(f"{path}: the STEP file contains no shapes")
    return r.OneShape()


def _ply_header(path: Path) -> str:
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if not head.startswith(b"ply"):
        raise InputError(f"{path}: not a PLY file (no 'ply' magic)")
    end = head.find(b"end_header")
    if end < 0:
        raise InputError(f"{path}: PLY header has no end_header in its first 64 KiB")
    return head[:end].decode("ascii", "replace")


def load_file_artifact(path: Path):
    """(artifact or raw dict, kind note) for a single file another tool may have written."""
    from splatbridge.artifacts import Gaussians, Mesh, SurfaceSamples, read_gaussians_ply
    from splatbridge.artifacts.cameras import read_transforms_json

    suf = path.suffix.lower()
    if suf == ".ply":
        header = _ply_header(path)
        if "f_dc_0" in header:
            g = read_gaussians_ply(path)
            if (path.parent / "meta.json").exists() and path.name == "gaussians.ply":
                return Gaussians.load(path.parent)
            return g
        if path.name == "mesh.ply" and (path.parent / "meta.json").exists():
            return Mesh.load(path.parent)
        if path.name == "samples.ply" and (path.parent / "meta.json").exists():
            return SurfaceSamples.load(path.parent)
        import trimesh

        try:
            t = trimesh.load(str(path), process=False, force="mesh")
        except Exception as exc:  # trimesh raises many types on bad input
            raise InputError(f"{path}: not a readable PLY ({type(exc).__name__}: {exc})") from None
        faces = np.asarray(getattr(t, "faces", np.zeros((0, 3))))
        if len(faces) == 0:
            raise InputError(f"{path}: PLY has neither 3DGS properties (f_dc_0 ...) nor faces; nothing to show")
        vc = None
        if getattr(t.visual, "kind", None) == "vertex":
            vc = np.asarray(t.visual.vertex_colors)
        return Mesh(np.asarray(t.vertices), faces, vertex_colors=vc)
    if suf in (".glb", ".gltf"):
        if suf == ".gltf":
            import trimesh

            return {"glb": trimesh.load(str(path)).export(file_type="glb")}
        data = path.read_bytes()
        if data[:4] != b"glTF":
            raise InputError(f"{path}: not a binary glTF (no 'glTF' magic)")
        return {"glb": data}
    if suf in (".step", ".stp"):
        return {"step": _read_step(path)}
    if suf == ".json" and (path.name.endswith("transforms.json") or _is_transforms(path)):
        cams = read_transforms_json(path)
        return {"cameras": cams, "images": _transforms_images(path)}
    raise InputError(f"{path}: cannot show '{suf or path.name}' files; splatbridge view opens {FILE_KINDS}")


def _is_transforms(path: Path) -> bool:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and "frames" in doc


def _transforms_images(path: Path) -> np.ndarray | None:
    """The frames' images (downscaled) when every file_path resolves, else None."""
    from PIL import Image

    doc = json.loads(path.read_text())
    out = []
    for fr in doc.get("frames", []):
        fp = fr.get("file_path")
        if not fp:
            return None
        cands = [path.parent / fp, path.parent / f"{fp}.png"]
        hit = next((c for c in cands if c.is_file()), None)
        if hit is None:
            return None
        with Image.open(hit) as im:
            im.thumbnail((MAX_IMAGE_PX, MAX_IMAGE_PX))
            out.append(np.asarray(im.convert("RGB")))
    if not out or len({a.shape for a in out}) != 1:
        return None
    return np.stack(out)


_ARTIFACT_FILES = {"gaussians.ply": "gaussians", "mesh.ply": "mesh", "samples.ply": "surface_samples",
                   "transforms.json": "cameras", "renders.npz": "render_set", "primitives.json": "primitives",
                   "brep.step": "brep", "model.step": "cad_model", "metrics.json": "metrics",
                   "report.html": "report"}


def _artifact_dir_kind(d: Path) -> str | None:
    for f, kind in _ARTIFACT_FILES.items():
        if (d / f).exists():
            return kind
    return None


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _fast_mesh(d: Path):
    """Mesh.load for the common case (binary little-endian, triangles only) by one np.frombuffer per element;
    plyfile builds one Python object per face (about 1 s per 100 k faces). None: use Mesh.load."""
    from splatbridge.artifacts import Mesh, read_json

    data = (d / "mesh.ply").read_bytes()
    end = data.find(b"end_header\n")
    if end < 0:
        return None
    lines = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        return None
    elements: list[tuple[str, int, list]] = []
    for ln in lines:
        t = ln.split()
        if t[:1] == ["element"]:
            elements.append((t[1], int(t[2]), []))
        elif t[:1] == ["property"] and elements:
            if t[1] == "list":
                if t[4] != "vertex_indices":
                    return None
                elements[-1][2].append(("_n", "<" + _PLY_TYPES[t[2]]))
                elements[-1][2].append(("vertex_indices", "<" + _PLY_TYPES[t[3]], (3,)))
            else:
                elements[-1][2].append((t[2], "<" + _PLY_TYPES[t[1]]))
    if [e[0] for e in elements] != ["vertex", "face"]:
        return None
    off = end + len(b"end_header\n")
    arrays = {}
    for name, n, fields in elements:
        dt = np.dtype(fields)
        arrays[name] = np.frombuffer(data, dt, n, off)
        off += dt.itemsize * n
    v, f = arrays["vertex"], arrays["face"]
    if len(f) and np.any(f["_n"] != 3):
        return None
    names = v.dtype.names
    meta = read_json(d / "meta.json")
    col = lambda a, ks: np.stack([a[k] for k in ks], 1) if all(k in a.dtype.names for k in ks) else None  # noqa: E731
    return Mesh(col(v, "xyz"), f["vertex_indices"], col(v, ("nx", "ny", "nz")),
                col(v, ("red", "green", "blue", "alpha")) if "red" in names else None,
                f["part_id"] if "part_id" in f.dtype.names else None,
                f["cad_face_id"] if "cad_face_id" in f.dtype.names else None,
                meta["part_names"], meta.get("part_colors"), meta.get("cad_faces", []), meta.get("units", "mm"),
                meta.get("frame", "z_up"))


def _load_artifact_dir(d: Path, kind: str):
    from splatbridge.artifacts import ARTIFACT_TYPES

    if kind == "mesh":
        m = _fast_mesh(d)
        if m is not None:
            return m

    if kind == "brep":  # OCP only: skip build123d's import
        from splatbridge.artifacts import BRep, read_json

        return BRep(_read_step(d / "brep.step"), read_json(d / "info.json") if (d / "info.json").exists() else {})
    if kind == "report":
        from splatbridge.artifacts import Report

        return Report({"report.html": (d / "report.html").read_bytes()})
    return ARTIFACT_TYPES[kind].load(d)


_KIND_OF_TYPE = {"Gaussians": "gaussians", "Mesh": "mesh", "SurfaceSamples": "surface_samples", "Cameras": "cameras",
                 "RenderSet": "render_set", "Primitives": "primitives", "BRep": "brep", "CadModel": "cad_model",
                 "Metrics": "metrics", "Report": "report", "Volume": "volume"}
SKIP_FROM_CACHE = {"volume"}  # dense grids: nothing to draw, costly to load
LAZY_KINDS = {"cad_model", "brep"}  # STEP: OCP (and build123d for assemblies) take seconds to import; loaded on first show


def open_run(run_dir: Path, cache_dir: str | Path | None = None, *, workers: int = 4) -> Scene:
    """Every node of ``run.json``: from outputs/<node>/ when written there, else from the cache by its key."""
    from concurrent.futures import ThreadPoolExecutor

    rec = json.loads((run_dir / "run.json").read_text())
    nodes = rec.get("nodes", {})
    cache = None
    try:
        from splatbridge.cache import Cache  # read-only use of the store the run wrote to

        cache = Cache(cache_dir)
        if not (Path(cache.root) / "keys").is_dir():
            cache = None
    except Exception:  # no usable cache: outputs only
        cache = None
    missing: dict[str, str] = {}
    tmp = Path(tempfile.mkdtemp(prefix="splatbridge-view-"))  # hard links to cache blobs, read-only use
    atexit.register(shutil.rmtree, tmp, True)

    def load(name: str):
        info = nodes[name]
        kind = _KIND_OF_TYPE.get(str(info.get("output_type")), None)
        out = run_dir / "outputs" / name
        src, origin = None, ""
        if out.is_dir():
            src, origin = out, "outputs"
            kind = _artifact_dir_kind(out) or kind
        elif kind in SKIP_FROM_CACHE:
            missing[name] = f"{info.get('output_type')}: nothing to draw"
            return name, None, ""
        elif cache is not None and info.get("key") and info.get("status", "ok") == "ok":
            m = cache.lookup(info["key"], verify=False)
            if m is not None:
                src, origin, kind = tmp / name, "cache", m.kind
                cache.materialize(m, src, link=True)
        if src is None or kind is None:
            missing[name] = "not in outputs/ and not in the cache" + (f" ({cache.root})" if cache else "")
            return name, None, ""
        if kind in LAZY_KINDS:  # loads when its toggle is first switched on
            return name, Lazy(kind, lambda d=src, k=kind: _load_artifact_dir(d, k)), origin
        return name, _load_artifact_dir(src, kind), origin

    with ThreadPoolExecutor(workers) as pool:
        loaded = list(pool.map(load, list(nodes)))
    arts = {n: a for n, a, _ in loaded if a is not None}
    origins = {n: o for n, _, o in loaded}
    ctx = Context(arts, rec)
    layers, bbox = [], None
    for n in nodes:
        if n in arts:
            L, bb = layer_for(n, arts[n], ctx, 1.0, op=nodes[n].get("op", ""), origin=origins[n])
            bbox = union_bbox(bbox, bb) if L.kind not in ("cameras",) else bbox
        else:
            L = Layer(n, "missing", nodes[n].get("op", ""), "", notes=[missing.get(n, "not loaded")])
        layers.append(L)
    if bbox is None:
        bbox = next((b for b in (layer_for(n, a, ctx, 1.0)[1] for n, a in arts.items()) if b is not None), None)
    scene = Scene(f"{rec.get('graph', 'run')} · {run_dir}", layers, _frame_of(arts.values()), bbox)
    scene.camera_centres = _camera_centres(arts.values())
    _rebind_diag(scene, ctx)
    _choose_visible(scene, set(rec.get("outputs", [])))
    return scene


def _camera_centres(arts) -> np.ndarray | None:
    from splatbridge.artifacts import Cameras, RenderSet

    out = []
    for a in arts:
        cams = a if isinstance(a, Cameras) else (a.cameras if isinstance(a, RenderSet) else None)
        if cams is not None and len(cams):
            out.append(np.linalg.inv(cams.w2c)[:, :3, 3])
    return np.concatenate(out) if out else None


def _frame_of(arts) -> str:
    for a in arts:
        f = getattr(a, "frame", None)
        if f:
            return f
    return "z_up"


def _rebind_diag(scene: Scene, ctx: Context) -> None:
    """Rebuild the layers' builders now that the scene size (for point / frustum sizes) is known."""
    d = scene.diagonal
    for i, L in enumerate(scene.layers):
        if L.kind in ("samples", "primitives", "cameras", "renders") and ctx.artifacts.get(L.name) is not None:
            new, _ = layer_for(L.name, ctx.artifacts[L.name], ctx, d, op=L.op, origin=L.origin)
            scene.layers[i] = new


def _choose_visible(scene: Scene, outputs: set[str]) -> None:
    drawable = [L for L in scene.layers if L.build is not None]
    for kind in STARTUP_PRIORITY:
        cands = [L for L in drawable if L.kind == kind]
        if cands:
            pick = [L for L in cands if L.name in outputs] or cands
            pick[-1].visible = True
            break
    cams = [L for L in drawable if L.kind == "cameras"] or [L for L in drawable if L.kind == "renders"]
    if cams:
        cams[0].visible = True


def open_path(path: str | Path, cache_dir: str | Path | None = None) -> Scene:
    """A run dir, an artifact folder (outputs/<node>) or one file -> Scene."""
    p = Path(path).expanduser()
    if not p.exists():
        raise InputError(f"{p}: no such file or directory")
    if p.is_dir():
        if (p / "run.json").is_file():
            return open_run(p, cache_dir)
        kind = _artifact_dir_kind(p)
        if kind is None:
            raise InputError(f"{p}: neither a run dir (no run.json) nor an artifact folder; splatbridge view opens {FILE_KINDS}")
        art = _load_artifact_dir(p, kind)
        ctx = Context({p.name: art}, None)
        L, bb = layer_for(p.name, art, ctx, 1.0)
        scene = Scene(str(p), [L], _frame_of([art]), bb)
        if L.kind in ("samples", "primitives", "cameras", "renders"):
            scene.layers[0], _ = layer_for(p.name, art, ctx, scene.diagonal)
        scene.layers[0].visible = True
        return scene
    art = load_file_artifact(p)
    name = p.stem if p.name != "transforms.json" else "cameras"
    if isinstance(art, dict) and "glb" in art:
        L = Layer(name, "glb", origin="file", build=lambda: [Item(f"{safe_name(name)}/glb", "glb", {"glb": art["glb"]})],
                  visible=True)
        return Scene(str(p), [L], "y_up", _glb_bbox(art["glb"]))
    if isinstance(art, dict) and "step" in art:
        L = Layer(name, "brep", origin="file", visible=True)
        L.build = lambda: brep_items(safe_name(name), art["step"], L)
        L.items()  # the bbox comes from the tessellation
        pts = np.concatenate([it.data["vertices"] for it in L.items()]) if L.items() else np.zeros((0, 3))
        return Scene(str(p), [L], "z_up", bbox_of(pts))
    if isinstance(art, dict) and "cameras" in art:
        cams = art["cameras"]
        bb = bbox_of(np.linalg.inv(cams.w2c)[:, :3, 3])
        scene = Scene(str(p), [], cams.frame, bb)
        L = Layer(name, "cameras", origin="file", visible=True, info={"cameras": len(cams)},
                  build=lambda: frustum_items(safe_name(name), cams, art["images"], None, scene.diagonal))
        if art["images"] is None:
            L.notes.append("images: not found beside transforms.json (frustums only)")
        scene.layers.append(L)
        return scene
    ctx = Context({name: art}, None)
    L, bb = layer_for(safe_name(name), art, ctx, 1.0)
    L.visible = True
    return Scene(str(p), [L], _frame_of([art]), bb)


def _glb_bbox(data: bytes) -> np.ndarray | None:
    import io

    import trimesh

    try:
        s = trimesh.load(io.BytesIO(data), file_type="glb")
        return np.asarray(s.bounds, np.float64)
    except Exception:  # the browser may still draw it; size the view by default then
        return None
