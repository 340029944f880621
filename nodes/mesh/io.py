"""Outside mesh files: ``mesh.load`` (PLY/OBJ/STL/GLB/glTF/OFF, validated) and ``mesh.export_glb``.

glTF is Y-up and in metres by its spec; Mesh artifacts here are Z-up millimetres (docs/conventions.md).
Both directions convert in one place: ``_ZUP_TO_YUP`` below. GLB export writes one node per part named
``o1.N`` (occurrence order) with ``{"label", "part"}`` in its extras and one material per part colour.
"""

from __future__ import annotations

import json
import struct
import warnings
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from splatbridge import InputError, InputPath, NodeError, atomic, node
from splatbridge.artifacts import Mesh

UNIT_TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "ft": 304.8}
_ZUP_TO_YUP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # (x, y, z)_zup -> (x, z, -y)_yup
DEGENERATE_REL_AREA = 1e-14  # face area below this × bbox diagonal² counts as degenerate (float64 noise)
FORMATS = (".ply", ".obj", ".stl", ".glb", ".gltf", ".off")


class MeshReadWarning(UserWarning):
    """mesh.load dropped or kept a defect, or skipped something in the file; the message gives the counts."""


# ------------------------------------------------------------------------------------------ checks


def mesh_defects(vertices: np.ndarray, faces: np.ndarray) -> dict[str, int]:
    """Counts of defects: non-finite vertices, degenerate faces (repeated index or ~zero area),
    non-manifold edges (> 2 faces), boundary edges (1 face), unreferenced vertices, duplicate faces (the
    same three vertices as an earlier face, either winding).

    vertices : (V, 3) float, faces : (F, 3) int
    """
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    out = {"nan_vertices": int((~np.isfinite(V)).any(1).sum()) if len(V) else 0}
    if not len(F):
        return {**out, "degenerate_faces": 0, "non_manifold_edges": 0, "boundary_edges": 0, "unreferenced_vertices": len(V),
                "duplicate_faces": 0}
    rep = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    finite = np.isfinite(V).all(1)
    Vf = np.where(finite[:, None], V, 0.0)
    area2 = np.linalg.norm(np.cross(Vf[F[:, 1]] - Vf[F[:, 0]], Vf[F[:, 2]] - Vf[F[:, 0]]), axis=1)
    diag = float(np.linalg.norm(Vf[finite].max(0) - Vf[finite].min(0))) if finite.any() else 0.0
    out["degenerate_faces"] = int((rep | (area2 <= 2 * DEGENERATE_REL_AREA * diag * diag)).sum())
    import trimesh

    counts = np.bincount(trimesh.Trimesh(Vf, F, process=False).edges_unique_inverse)  # faces per edge
    out["non_manifold_edges"] = int((counts > 2).sum())
    out["boundary_edges"] = int((counts == 1).sum())
    out["unreferenced_vertices"] = int(len(V) - len(np.unique(F)))
    S = np.sort(F, axis=1)
    S = S[np.lexsort(S.T[::-1])]
    out["duplicate_faces"] = int((S[1:] == S[:-1]).all(1).sum())
    return out


# ------------------------------------------------------------------------------------------ load


def _glb_json(path: Path) -> dict | None:
    """The JSON chunk of a .glb (or the whole .gltf); None if unreadable (trimesh then reports)."""
    try:
        data = path.read_bytes()
        if path.suffix.lower() == ".gltf":
            return json.loads(data)
        magic, _, _ = struct.unpack_from("<4sII", data, 0)
        clen, ctype = struct.unpack_from("<II", data, 12)
        if magic != b"glTF" or ctype != 0x4E4F534A:
            return None
        return json.loads(data[20:20 + clen])
    except (OSError, ValueError, struct.error):
        return None


def _load_parts(path: Path, notes: list[str]):
    """([(name, vertices, faces, rgb or None, vertex colours or None, uvs or None, texture or None,
    [unsupported material features])] in file order, [scene nodes skipped because they hold no triangle
    mesh, as "name (type)"]). Texture conversions (16-bit, palette...) are appended to ``notes``."""
    import trimesh

    skipped: list[str] = []
    from .appearance import gltf_unsupported, mtl_unsupported

    mtl_features = mtl_unsupported(path) if path.suffix.lower() == ".obj" else {}

    ext = path.suffix.lower()
    try:
        loaded = trimesh.load(str(path), process=False, force=None)
    except Exception as exc:  # trimesh raises many types on bad files
        raise InputError(f"{path}: not a readable {ext[1:].upper()} mesh ({type(exc).__name__}: {exc})") from None
    parts = []
    if isinstance(loaded, trimesh.Scene):
        labels, colors, order = {}, {}, {}
        js = _glb_json(path) if ext in (".glb", ".gltf") else None
        features = gltf_unsupported(js) if js else {}
        if js:  # names, labels and exact colours from the file itself (trimesh rounds colours to uint8)
            for k, nd in enumerate(js.get("nodes", [])):
                name = nd.get("name")
                ex = nd.get("extras") or {}
                order[name] = k
                if isinstance(ex, dict) and "label" in ex:
                    labels[name] = str(ex["label"])
                try:
                    prim = js["meshes"][nd["mesh"]]["primitives"][0]
                    pbr = js["materials"][prim["material"]]["pbrMetallicRoughness"]
                    if "baseColorFactor" in pbr:
                        colors[name] = [float(c) for c in pbr["baseColorFactor"][:3]]
                    elif "baseColorTexture" in pbr:  # the glTF default factor is 1 (trimesh reports a grey)
                        colors[name] = [1.0, 1.0, 1.0]
                except (KeyError, IndexError, TypeError):
                    pass
        names = sorted(loaded.graph.nodes_geometry, key=lambda n: (order.get(n, len(order)), str(n)))
        for node_name in names:
            T, geom_name = loaded.graph[node_name]
            g = loaded.geometry[geom_name]
            if not isinstance(g, trimesh.Trimesh):
                skipped.append(f"{node_name} ({type(g).__name__})")
                continue
            v = trimesh.transform_points(np.asarray(g.vertices, float), T) if len(g.vertices) else np.zeros((0, 3))
            rgb, vc = _colors(g)
            label = labels.get(node_name, node_name)
            uv, tex = texture_of(g, path, label, notes)
            if tex is not None and (rgb is None or ext == ".obj"):
                rgb = [1.0, 1.0, 1.0]  # glTF's default baseColorFactor; OBJ map_Kd replaces Kd
            feats = features.get(node_name, []) if js else mtl_features.get(_material_name(g), [])
            parts.append((label, v, np.asarray(g.faces), colors.get(node_name, rgb), vc, uv, tex, feats))
    elif isinstance(loaded, trimesh.Trimesh):
        uv, tex = texture_of(loaded, path, path.stem, notes)
        rgb, vc = _colors(loaded)
        if tex is not None:
            rgb, vc = [1.0, 1.0, 1.0], None  # map_Kd replaces Kd (as Blender and trimesh show it)
        parts.append((path.stem, np.asarray(loaded.vertices, float), np.asarray(loaded.faces), rgb, vc, uv, tex,
                      mtl_features.get(_material_name(loaded), [])))
    else:
        raise InputError(f"{path}: contains no triangle mesh (trimesh read a {type(loaded).__name__})")
    return parts, skipped


def _material_name(g) -> str | None:
    mat = getattr(g.visual, "material", None)
    return getattr(mat, "name", None)


def texture_of(g, path: Path, part: str, notes: list[str]):
    """(uvs (V, 2) float32 or None, base-colour texture (H, W, 4) uint8 or None) of a trimesh geometry."""
    from .appearance import image_rgba

    vis = g.visual
    if getattr(vis, "kind", None) != "texture":
        return None, None
    uv = getattr(vis, "uv", None)
    mat = getattr(vis, "material", None)
    img = getattr(mat, "baseColorTexture", None) if mat is not None else None
    if img is None and mat is not None:
        img = getattr(mat, "image", None)
    if uv is None or img is None or len(uv) != len(g.vertices):
        return None, None
    return gltf_exact_uvs(uv), image_rgba(img, f"{path}: part '{part}'", notes)


def gltf_exact_uvs(uv) -> np.ndarray:
    """(V, 2) float32 UVs whose v survives glTF's flip (v_file = 1 - v in float32) both ways exactly.

    A v below 0.5 can carry bits that 1 - v cannot hold in float32; it is rounded once here (≤ 1 ulp of
    1.0, 6e-8) so that load -> export_glb -> load returns identical UVs. UVs a glTF read gives are
    unchanged by this."""
    uv = np.asarray(uv, np.float32).copy()
    uv[:, 1] = (1.0 - (1.0 - uv[:, 1]).astype(np.float32)).astype(np.float32)
    return uv


def _declared_counts(path: Path) -> tuple[int, int] | None:
    """(vertices, faces) a PLY or OFF header declares, or None (other formats, unparsable header)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return None
    ext = path.suffix.lower()
    try:
        if ext == ".ply":
            text = head.split(b"end_header")[0].decode("ascii", "replace")
            counts = {ln.split()[1]: int(ln.split()[2]) for ln in text.splitlines()
                      if ln.startswith("element ") and len(ln.split()) == 3}
            return counts.get("vertex"), counts.get("face")
        if ext == ".off":
            words = [ln.split("#")[0].split() for ln in head.decode("ascii", "replace").splitlines()]
            words = [w for w in words if w]
            first = words[0]
            nums = first[1:] if first[0].upper().endswith("OFF") and len(first) > 1 else words[1]
            return int(nums[0]), int(nums[1])
    except (IndexError, ValueError):
        return None
    return None


MAX_LISTED = 10  # line numbers / names quoted in a message


def _listed(items: list) -> str:
    more = f", ... ({len(items) - MAX_LISTED} more)" if len(items) > MAX_LISTED else ""
    return ", ".join(map(str, items[:MAX_LISTED])) + more


def _short_faces(path: Path) -> tuple[int | None, list[int]]:
    """(triangles the file's polygons make, [1-based line (OBJ) or face (PLY) numbers of faces with fewer
    than three vertex indices]); (None, []) for other formats or an unreadable file. trimesh drops such
    faces without a word; this finds them so the reader can say so."""
    ext = path.suffix.lower()
    try:
        if ext == ".obj":
            tris, short = 0, []
            with open(path, "rb") as fh:
                for i, ln in enumerate(fh, 1):
                    if ln[:2] in (b"f ", b"f\t"):
                        n = len(ln.split(b"#")[0].split()) - 1
                        if n < 3:
                            short.append(i)
                        else:
                            tris += n - 2
            return tris, short
        if ext == ".ply":
            from plyfile import PlyData

            ply = PlyData.read(str(path))
            if "face" not in ply:
                return 0, []
            face = ply["face"].data
            name = next(n for n in face.dtype.names if n in ("vertex_indices", "vertex_index"))
            lens = np.array([len(x) for x in face[name]], np.int64)
            return int(np.maximum(lens - 2, 0).sum()), (np.nonzero(lens < 3)[0] + 1).tolist()
    except Exception:  # an unreadable file is reported by the loader itself
        return None, []
    return None, []


def _check_declared_counts(path: Path, n_vertices: int, n_faces: int) -> None:
    """InputError if a PLY/OFF file holds fewer vertices or faces than its header declares (truncation).

    Polygons are triangulated on load, so more triangles than declared faces is fine; fewer is not."""
    declared = _declared_counts(path)
    if declared is None:
        return
    dv, df = declared
    if (dv is not None and n_vertices < dv) or (df is not None and n_faces < df):
        raise InputError(f"{path}: truncated or corrupt {path.suffix[1:].upper()}: the header declares {dv} vertices "
                         f"and {df} faces, the file holds {n_vertices} vertices and {n_faces} faces")


def _colors(g):
    """(part rgb in [0,1] or None, (V,4) uint8 vertex colours or None) of a trimesh geometry."""
    rgb, vc = None, None
    vis = g.visual
    if getattr(vis, "kind", None) == "vertex":
        vc = np.asarray(vis.vertex_colors, np.uint8)
    mat = getattr(vis, "material", None)
    if mat is not None:
        base = getattr(mat, "baseColorFactor", None)
        if base is None and hasattr(mat, "main_color"):
            base = mat.main_color
        if base is not None:
            base = np.asarray(base, float)
            rgb = (base[:3] / (255.0 if base.max() > 1.0 or base.dtype.kind == "u" else 1.0)).tolist()
    return rgb, vc


@node("mesh.load", version="3")
def load(
    *,
    path: InputPath,
    units: Literal["auto", "mm", "cm", "m", "in", "ft"] = "auto",
    scale: Annotated[float, Field(gt=0, description="extra factor applied after the unit conversion")] = 1.0,
    allow_defects: bool = False,
    missing_textures: Annotated[Literal["error", "warn"], Field(
        description="a texture or material file the mesh names but that does not exist: error, or warn and "
                    "load the part untextured")] = "error",
) -> Mesh:
    """Read a PLY/OBJ/STL/GLB/glTF/OFF mesh into a validated Mesh (Z-up, millimetres).

    units: the file's length unit; "auto" = metres for glTF/GLB (the glTF spec), millimetres for the
    unit-less formats. Vertices are converted to mm and multiplied by ``scale``. glTF is rotated from
    Y-up to Z-up. Each scene node becomes a part (name = extras label or node name). STL vertices that
    are exactly equal are merged (STL stores triangle soup); nothing else is changed.
    Empty files and bad indices are always errors. Elements that cannot be kept (faces with fewer than
    three indices, which trimesh would drop silently; NaN/inf vertices) are errors naming each, unless
    ``allow_defects``: then they are dropped (NaN vertices with the faces using them) and a
    ``MeshReadWarning`` gives the counts. Degenerate, duplicate faces and non-manifold edges are errors
    unless ``allow_defects`` (then the mesh passes unchanged for a repair node, with a warning).
    Skipped scene nodes without triangles and parts without faces are always warned about.

    Appearance (docs/textures.md): per-vertex UVs and the base-colour texture of each part (glTF
    ``baseColorTexture`` × ``baseColorFactor``, OBJ ``map_Kd``, which replaces ``Kd``), embedded or external, any size,
    8- or 16-bit (16-bit is rounded to 8-bit, with a warning); vertex colours. Material features the
    pipeline does not use (normal / occlusion / emissive / metallic-roughness maps, alpha modes,
    extensions) are listed per part in ``Mesh.unsupported_material`` and in a warning. A texture or
    material file that is named but missing is an InputError, or a warning with ``missing_textures=warn``.
    """
    p = Path(path).expanduser()
    ext = p.suffix.lower()
    if ext not in FORMATS:
        raise InputError(f"{p}: unsupported mesh format '{ext}', expected one of {', '.join(FORMATS)}")
    if not p.is_file():
        raise InputError(f"{p}: file not found")
    if p.stat().st_size == 0:
        raise InputError(f"{p}: empty file (0 bytes)")
    from .appearance import missing_texture_files

    notes: list[str] = []  # changes that lose no geometry: always a warning
    missing = missing_texture_files(p)
    if missing and missing_textures == "error":
        raise InputError(f"{p}: names texture / material file(s) that do not exist: {_listed(missing)}; "
                         "put them beside the mesh or pass missing_textures=warn to load it untextured")
    if missing:
        notes.append(f"missing texture / material file(s), loaded untextured: {_listed(missing)}")
    parts, skipped = _load_parts(p, notes)
    dropped: list[str] = []  # elements the file has and the mesh will not: an error unless allow_defects
    n_tri = sum(len(q[2]) for q in parts)
    expected, short = _short_faces(p) if ext in (".obj", ".ply") else (None, [])
    if short:
        where = "line" if ext == ".obj" else "face"
        dropped.append(f"{len(short)} face(s) with fewer than 3 vertex indices ({where} {_listed(short)})")
    if expected is not None and n_tri < expected:
        dropped.append(f"{expected - n_tri} more triangle(s) the file describes but the parser did not return")
    if not short:
        _check_declared_counts(p, sum(len(q[1]) for q in parts), n_tri)
    if skipped:
        notes.append(f"skipped {len(skipped)} scene node(s) holding no triangle mesh: {_listed(skipped)}")
    empty = [q[0] for q in parts if not len(q[2])]
    parts = [q for q in parts if len(q[2])]
    if empty and parts:
        notes.append(f"skipped {len(empty)} part(s) without faces: {_listed(empty)}")
    if not parts:
        raise InputError(f"{p}: contains no triangles")
    gl = ext in (".glb", ".gltf")
    factor = UNIT_TO_MM["m" if units == "auto" and gl else "mm" if units == "auto" else units] * scale
    Vs, Fs, FP, names, pcols, vcols, uvs, texs, feats = [], [], [], [], [], [], [], [], []
    nv = 0
    for i, (name, v, f, rgb, vc, uv, tex, feat) in enumerate(parts):
        f = np.asarray(f, np.int64)
        if f.ndim != 2 or f.shape[1] != 3:
            raise InputError(f"{p}: part '{name}' has faces of shape {f.shape}, expected (F, 3) triangles")
        if f.min() < 0 or f.max() >= len(v):
            raise InputError(f"{p}: part '{name}' has face indices in [{f.min()}, {f.max()}] for {len(v)} vertices")
        if ext == ".stl":
            uniq, inv = np.unique(v, axis=0, return_inverse=True)
            v, f, vc, uv = uniq, inv.reshape(-1)[f], None, None
        if vc is not None and len(vc) != len(v):
            notes.append(f"part '{name}': ignored {len(vc)} vertex colours for {len(v)} vertices")
            vc = None
        Vs.append(v)
        Fs.append(f + nv)
        FP.append(np.full(len(f), i, np.int32))
        names.append(name)
        pcols.append(rgb)
        vcols.append(vc)
        uvs.append(uv)
        texs.append(tex)
        feats.append(feat)
        nv += len(v)
    V = np.concatenate(Vs)
    F = np.concatenate(Fs)
    FP = np.concatenate(FP)
    d = mesh_defects(V, F)
    if d["nan_vertices"]:
        bad_v = ~np.isfinite(V).all(1)
        bad_f = bad_v[F].any(1)
        dropped.append(f"{d['nan_vertices']} vertex(es) with NaN or inf coordinates and the {int(bad_f.sum())} "
                       f"face(s) using them")
        if allow_defects:  # drop them; keep the vertex numbering of the rest compact
            keep_v = ~bad_v
            remap = np.cumsum(keep_v) - 1
            F, FP = remap[F[~bad_f]], FP[~bad_f]
            V = V[keep_v]
            starts = np.cumsum([0] + [len(v) for v in Vs])
            vcols = [vc[keep_v[a:b]] if vc is not None else None for vc, a, b in zip(vcols, starts[:-1], starts[1:])]
            uvs = [uv[keep_v[a:b]] if uv is not None else None for uv, a, b in zip(uvs, starts[:-1], starts[1:])]
            Vs = [v[keep_v[a:b]] for v, a, b in zip(Vs, starts[:-1], starts[1:])]
            if not len(F):
                raise InputError(f"{p}: every face uses a vertex with NaN or inf coordinates")
            d = mesh_defects(V, F)
    if dropped and not allow_defects:
        raise InputError(f"{p}: " + "; ".join(dropped) + "; fix the file or pass allow_defects=true to load the rest "
                         "(with a warning naming what was dropped)")
    kept = []
    if d["degenerate_faces"] or d["non_manifold_edges"]:
        kept.append(f"{d['degenerate_faces']} degenerate (zero-area or repeated-index) face(s) and "
                    f"{d['non_manifold_edges']} non-manifold edge(s) (shared by > 2 faces)")
    if d["duplicate_faces"]:
        kept.append(f"{d['duplicate_faces']} duplicate face(s) (same three vertices as another)")
    if kept and not allow_defects:
        raise InputError(f"{p}: " + " and ".join(kept) + f" of {len(F)} faces; "
                         "repair the mesh or pass allow_defects=true to keep it as is")
    for msg in (["dropped " + x for x in dropped] + notes
                + ([f"kept as is (allow_defects): {' and '.join(kept)} of {len(F)} faces"] if kept else [])):
        warnings.warn(f"mesh.load: {p}: {msg}", MeshReadWarning, stacklevel=2)
    if gl:
        V = V @ _ZUP_TO_YUP  # inverse rotation (orthonormal): y_up -> z_up
    V = V * factor
    seen: dict[str, int] = {}
    for i, n in enumerate(names):  # unique part names, deterministic suffixes
        if n in seen:
            seen[n] += 1
            names[i] = f"{n}_{seen[n]}"
        else:
            seen[n] = 1
    unsupported = {n: list(ft) for n, ft in zip(names, feats) if ft}
    if unsupported:
        warnings.warn(f"mesh.load: {p}: material features not used (kept in Mesh.unsupported_material): "
                      + "; ".join(f"{n}: {', '.join(ft)}" for n, ft in unsupported.items()), MeshReadWarning, stacklevel=2)
    textures, part_textures, vertex_uvs = [], None, None
    if any(t is not None for t in texs):
        digests: dict[bytes, int] = {}  # parts sharing one image share one texture
        part_textures = []
        for t in texs:
            if t is None:
                part_textures.append(-1)
                continue
            key = t.shape[:2] + (t.tobytes(),)
            if key not in digests:
                digests[key] = len(textures)
                textures.append(t)
            part_textures.append(digests[key])
        vertex_uvs = np.concatenate([uv if uv is not None and t is not None else np.zeros((len(v), 2), np.float32)
                                     for uv, t, v in zip(uvs, texs, Vs)])
    colors = None
    if any(c is not None for c in vcols) or any(c is not None for c in pcols):
        colors = np.concatenate([
            vc if vc is not None else np.tile(np.array([*(np.asarray(pc if pc else [0.7, 0.7, 0.7]) * 255).round(), 255], np.uint8), (len(v), 1))
            for vc, pc, v in zip(vcols, pcols, Vs)])
    part_colors = [list(map(float, c)) if c is not None else [0.7, 0.7, 0.7] for c in pcols]
    return Mesh(V, F, None, colors, FP, None, names, part_colors, [], units="mm", frame="z_up", vertex_uvs=vertex_uvs,
                textures=textures, part_textures=part_textures, unsupported_material=unsupported)


# ------------------------------------------------------------------------------------------ export


def _pad4(b: bytes, fill: bytes = b"\0") -> bytes:
    return b + fill * (-len(b) % 4)


def glb_bytes(mesh: Mesh) -> bytes:
    """A binary glTF 2.0 of ``mesh``: one node per part (``o1.N``, extras {label, part}), Y-up metres;
    textured parts get TEXCOORD_0 and a baseColorTexture (the texture as an embedded PNG)."""
    if len(mesh.faces) == 0:
        raise InputError("mesh.export_glb: the mesh has no faces; refusing to write an empty GLB")
    if mesh.units not in UNIT_TO_MM:
        raise InputError(f"mesh.export_glb: unknown mesh units {mesh.units!r}, expected one of {list(UNIT_TO_MM)}")
    to_m = UNIT_TO_MM[mesh.units] / 1000.0
    rot = _ZUP_TO_YUP if mesh.frame == "z_up" else np.eye(3)
    blob = bytearray()
    views, accessors, nodes, meshes, materials = [], [], [], [], []
    images, textures = [], []
    tex_index: dict[int, int] = {}  # Mesh texture -> glTF texture

    def add(arr: np.ndarray, comp: int, typ: str, target: int | None, minmax: bool = False) -> int:
        data = np.ascontiguousarray(arr).tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data), **({"target": target} if target else {})})
        blob.extend(_pad4(data))
        acc = {"bufferView": len(views) - 1, "componentType": comp, "count": int(len(arr)), "type": typ}
        if minmax:
            acc["min"] = arr.min(0).astype(float).tolist()
            acc["max"] = arr.max(0).astype(float).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    colors = mesh.part_colors or [[0.7, 0.7, 0.7]] * len(mesh.part_names)
    for pi, label in enumerate(mesh.part_names):
        fmask = mesh.face_part == pi
        if not fmask.any():
            continue
        used, inv = np.unique(mesh.faces[fmask], return_inverse=True)
        pos = (mesh.vertices[used] @ rot.T * to_m).astype(np.float32)
        attrs = {"POSITION": add(pos, 5126, "VEC3", 34962, True)}
        if mesh.vertex_normals is not None:
            attrs["NORMAL"] = add((mesh.vertex_normals[used] @ rot.T).astype(np.float32), 5126, "VEC3", 34962)
        ti = mesh.part_textures[pi] if mesh.part_textures else -1
        pbr = {}
        if ti >= 0:
            # glTF v points down: v_file = 1 - v, exact in float32 for the UVs a glTF read gives (docs/textures.md)
            uv = mesh.vertex_uvs[used].astype(np.float64)
            attrs["TEXCOORD_0"] = add(np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1).astype(np.float32), 5126, "VEC2", 34962)
            if ti not in tex_index:
                from splatbridge.artifacts.mesh import png_bytes

                png = png_bytes(mesh.textures[ti])
                views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(png)})
                blob.extend(_pad4(png))
                images.append({"bufferView": len(views) - 1, "mimeType": "image/png"})
                textures.append({"source": len(images) - 1, "sampler": 0})
                tex_index[ti] = len(textures) - 1
            pbr["baseColorTexture"] = {"index": tex_index[ti]}
        idx = add(inv.reshape(-1).astype(np.uint32), 5125, "SCALAR", 34963)
        rgb = [float(c) for c in colors[pi][:3]]
        materials.append({"name": label, "pbrMetallicRoughness": {"baseColorFactor": [*rgb, 1.0], **pbr,
                                                                  "metallicFactor": 0.0, "roughnessFactor": 0.8}})
        meshes.append({"name": label, "primitives": [{"attributes": attrs, "indices": idx, "material": len(materials) - 1, "mode": 4}]})
        nodes.append({"name": f"o1.{pi + 1}", "mesh": len(meshes) - 1, "extras": {"label": label, "part": pi}})
    gltf = {
        "asset": {"version": "2.0", "generator": "splatbridge mesh.export_glb"},
        "scene": 0,
        "scenes": [{"name": "assembly", "nodes": list(range(len(nodes))),
                    "extras": {"source_units": mesh.units, "source_frame": mesh.frame}}],
        "nodes": nodes, "meshes": meshes, "materials": materials, "accessors": accessors, "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    if textures:  # REPEAT wrapping (10497), trilinear filtering: what nodes/mesh/texture.py does
        gltf.update(images=images, textures=textures,
                    samplers=[{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}])
    js = _pad4(json.dumps(gltf, separators=(",", ":")).encode(), b" ")
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(blob), 0x004E4942) + bytes(blob)
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def check_glb(path: Path, mesh: Mesh) -> None:
    """Re-read ``path`` with trimesh and from its JSON; NodeError if a part, name or colour is lost."""
    import trimesh

    try:
        scene = trimesh.load(str(path), force="scene", process=False)
    except Exception as exc:
        raise NodeError(f"mesh.export_glb: {path} was written but trimesh cannot read it ({exc})") from None
    js = _glb_json(path) or {}
    present = [pi for pi in range(len(mesh.part_names)) if (mesh.face_part == pi).any()]
    want = {f"o1.{pi + 1}": mesh.part_names[pi] for pi in present}
    got = {nd.get("name"): (nd.get("extras") or {}).get("label") for nd in js.get("nodes", [])}
    problems = []
    if len(scene.graph.nodes_geometry) != len(want):
        problems.append(f"{len(scene.graph.nodes_geometry)} mesh nodes read back, {len(want)} parts written")
    lost = [f"{k} ({v})" for k, v in want.items() if got.get(k) != v or k not in scene.graph.nodes_geometry]
    if lost:
        problems.append(f"node names / labels lost: {lost}")
    n_tex = len({t for pi, t in enumerate(mesh.part_textures or []) if t >= 0 and pi in present})
    if len(js.get("images", [])) != n_tex:
        problems.append(f"{len(js.get('images', []))} images written, {n_tex} textures in the mesh")
    untextured = [nm for nm, g in scene.geometry.items()
                  if n_tex and getattr(g.visual, "kind", None) == "texture" and getattr(g.visual, "uv", None) is None]
    if untextured:
        problems.append(f"UVs lost on {untextured}")
    if problems:
        raise NodeError(f"mesh.export_glb: {path}: " + "; ".join(problems))


@node("mesh.export_glb", version="2", always_run=True)
def export_glb(mesh: Mesh, *, path: str, overwrite: bool = True) -> Mesh:
    """Write ``mesh`` to ``path`` as binary glTF (one node ``o1.N`` per part, label in the node's extras,
    one material per part colour with its base-colour texture embedded as PNG, Y-up metres per the glTF
    spec), atomically; re-read it and fail if a
    part or label is lost. Returns the mesh unchanged so a graph can export and keep going."""
    p = Path(path).expanduser()
    if p.suffix.lower() != ".glb":
        raise InputError(f"mesh.export_glb: path '{path}' should end in .glb")
    if p.exists() and not overwrite:
        raise InputError(f"mesh.export_glb: '{path}' exists and overwrite is false")
    if p.is_dir():
        raise InputError(f"mesh.export_glb: '{path}' is a folder, expected a .glb file path")
    data = glb_bytes(mesh)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        with atomic.target(p, suffix=".tmp.glb") as tmp:
            tmp.write_bytes(data)
            check_glb(tmp, mesh)  # before replacing: a bad export never clobbers a good file
    except OSError as exc:  # parent is a file, read-only folder, full disk
        raise NodeError(f"mesh.export_glb: cannot write '{path}' ({exc.strerror or exc})", op="mesh.export_glb") from exc
    return mesh
