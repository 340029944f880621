"""Advice from the methods database and the diagnostic rules: `recommend(source, target, goal)` prints the seed's
"Conversion Recommendation" template, `compare(a, b)` its "Method A vs Method B" table.

A route is (source, target) -> pipeline steps (op, why, key params) for a goal, the methods it follows (their
quality/speed classes come from methods.yaml), the diagnose.* rules that guard it (their fire conditions and
fixes come from diagnose/rules.py) and the graph in graphs/ that runs it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from splatbridge import InputError

from ..diagnose.rules import RULES
from .methods import Method, find_method, load_methods
from .sdf_route import sdf_route

SOURCES = ("cad", "mesh", "points", "images", "3dgs")
TARGETS = ("3dgs", "mesh", "brep", "images")
GOALS = ("geometry", "appearance", "speed", "deformation", "printing")

_LABEL = {"cad": "CAD (B-rep STEP)", "mesh": "triangle mesh", "points": "oriented point cloud",
          "images": "posed multi-view images", "3dgs": "3D Gaussian Splatting model", "brep": "B-rep (STEP)"}
_GOAL_TEXT = {"geometry": "accurate geometry", "appearance": "highest rendering fidelity", "speed": "fastest result",
              "deformation": "deformable / animatable result", "printing": "3D-printable (watertight, manifold) result"}


@dataclass
class Step:
    op: str
    why: str
    params: dict[str, str] = field(default_factory=dict)


@dataclass
class Route:
    steps: list[Step]
    methods: list[str]  # names in methods.yaml, primary first
    checks: list[str]  # rule ids in diagnose/rules.py
    graph: str | None  # graph name in graphs/, or None
    note: str = ""


def _validate(source: str, target: str, goal: str) -> None:
    bad = []
    for what, val, valid in (("--from", source, SOURCES), ("--to", target, TARGETS), ("--goal", goal, GOALS)):
        if val not in valid:
            bad.append(f"{what} must be one of {{{','.join(valid)}}}, got {val!r}")
    if bad:
        raise InputError("recommend: " + "; ".join(bad))


# -- building blocks ------------------------------------------------------------------------------------------

def _load(source: str) -> list[Step]:
    return {
        "cad": [Step("cad.load_step", "read the STEP assembly; product names become part labels (or cad.template)"),
                Step("cad.tessellate", "triangulate every B-rep face, keeping its CAD surface type and parameters",
                     {"tolerance": "0.02 (chord error, mm; smaller for small radii)", "angular_tolerance": "0.1 rad"})],
        "mesh": [Step("mesh.load", "read PLY/STL/OBJ/GLB and validate it (no NaN, no zero-area faces, units)")],
        "points": [Step("(SurfaceSamples PLY)", "load the cloud as a SurfaceSamples artifact (x y z nx ny nz); no "
                        "loader op exists yet - normals are required"),
                   Step("gaussians.from_samples", "one flat Gaussian per point, so the Gaussian-based extractors apply",
                        {"scale_mode": "spacing", "opacity": "0.9"})],
        "images": [Step("cameras.load", "read transforms.json / COLMAP poses; the images are the fitting targets")],
        "3dgs": [Step("gaussians.load_ply", "read the INRIA 3DGS PLY (SH degree 0-3, extra columns tolerated)")],
    }[source]


def _sample(goal: str) -> Step:
    if goal == "geometry" or goal == "printing":
        return Step("sample.curvature", "more samples on small radii so cylinders do not facet",
                    {"n": "20000", "seed": "0"})
    if goal == "speed":
        return Step("sample.area_weighted", "uniform by area, the fastest sampler", {"n": "20000"})
    return Step("sample.poisson_disk", "blue-noise samples, even coverage for appearance", {"n": "20000", "seed": "0"})


_INIT = Step("gaussians.from_samples", "one flat Gaussian per sample, oriented by the normal, colour from the part",
             {"scale_mode": "spacing (seed: [sqrt(A)/2, sqrt(A)/2, 0.01])", "opacity": "0.9", "sh_degree": "0-1 (3 for appearance)"})
_ORBIT = Step("cameras.orbit", "views around the object's bbox (scale-aware distance)",
              {"n_views": "24", "layout": "fibonacci", "n_rings": "3"})
_GT = Step("render.mesh", "ground-truth RGB/depth/normal/part-id targets from the mesh")


def _fit(goal: str) -> Step:
    if goal in ("geometry", "printing"):
        return Step("fit.gaussians", "photometric fit with flat, surface-attracted Gaussians (2DGS-like surfels)",
                    {"flatness": "0.1", "depth_normal": "0.05", "mesh_attraction": "0.1 (when a mesh is given)",
                     "sh_degree": "1", "prune_opacity": "0.05"})
    return Step("fit.gaussians", "photometric fit of 3DGS ellipsoids",
                {"sh_degree": "3", "sh_increase_every": "250", "prune_opacity": "0.005", "iterations": "1000 (30000 in the paper)"})


def _to_mesh(goal: str) -> list[Step]:
    if goal == "speed":
        return [Step("extract.opacity_levelset", "iso-surface of the Gaussian opacity field, no depth rendering",
                     {"level": "0.3", "resolution": "192"})]
    if goal == "printing":
        return [_ORBIT,
                Step("extract.poisson", "SuGaR-style screened Poisson from back-projected depth, density-trimmed",
                     {"source": "depth", "min_opacity": "0.5", "depth": "10", "trim_quantile": "0.1"}),
                Step("repair.watertight", "close what is left and guarantee a watertight manifold", {"method": "auto"})]
    return [_ORBIT,
            Step("extract.tsdf", "render median depth per view, fuse a TSDF, marching cubes, keep the largest clusters",
                 {"voxel_size": "None = 0.004 x scene diagonal", "sdf_trunc_voxels": "5", "depth": "median"})]


_REVERSE = [Step("reverse.prefilter", "statistical outlier removal so RANSAC sees clean points",
                 {"k": "16", "std_ratio": "2.0"}),
            Step("reverse.primitives", "Efficient RANSAC: planes, cylinders, cones, spheres, tori",
                 {"epsilon": "None = 1 % of bbox diagonal", "normal_threshold": "0.9", "min_points": "0.01"}),
            Step("reverse.nurbs", "free-form leftovers as NURBS patches"),
            Step("reverse.brep", "sew the analytic faces into a solid and write STEP (analytic faces, not triangles)")]


def _route(source: str, target: str, goal: str) -> Route:
    """The steps, methods, checks and graph for one conversion (target: 3dgs, mesh, brep or images)."""
    return {"3dgs": _route_to_3dgs, "mesh": _route_to_mesh, "brep": _route_to_brep}.get(target, _route_to_images)(
        source, goal)


def _route_to_3dgs(source: str, goal: str) -> Route:
    mesh_src = source in ("cad", "mesh")
    if source == "3dgs":
        return Route(_load(source) + [Step("diagnose.gaussians", "measure floaters, thickness, SH overfitting"),
                                      _fit(goal)], ["3DGS", "2DGS"], ["floaters", "thickness", "sh_overfit"], None,
                     "Already 3DGS: diagnose, then refit with the fixes the diagnosis names.")
    if source == "images":
        return Route(_load(source) + [_fit(goal), Step("render.gaussians", "check renders against held-out views")],
                     ["2DGS" if goal in ("geometry", "printing") else "3DGS", "3DGS"],
                     ["coverage", "floaters", "off_surface", "thickness", "sh_overfit"], None,
                     "No shipped graph starts from photos: use mesh_to_gaussians with its gt node replaced by your images.")
    pre = _load(source) if source != "points" else _load(source)
    if goal == "speed":
        return Route(pre + ([_sample(goal)] if mesh_src else []) + [_INIT,
                     Step("gaussians.save_ply", "viewer-safe INRIA PLY")],
                     ["Mesh2Splat", "3DGS"], ["faceting", "thickness"] if source == "cad" else ["thickness"],
                     "mesh_to_gaussians", "Mesh2Splat-style: no optimisation; run mesh_to_gaussians up to its init node.")
    if goal == "deformation":
        steps = pre + [Step("gaussians.from_mesh_faces", "Gaussians on the faces they will follow"),
                       Step("gaussians.bind_to_mesh", "face id + barycentrics + normal offset per Gaussian (MaGS)"),
                       Step("gaussians.follow_mesh", "re-pose the Gaussians when the mesh deforms"),
                       Step("render.gaussians", "render with mesh occlusion (UniMGS-style single pass)")]
        return Route(steps, ["MaGS", "UniMGS", "MeshGS"], ["off_surface", "thickness"], "robot_arm_deform")
    steps = pre + ([_sample(goal)] if mesh_src else []) + [_INIT, _ORBIT, _GT, _fit(goal),
                                                          Step("render.gaussians", "renders to score"),
                                                          Step("evaluate.images", "PSNR/SSIM against the targets")]
    methods = ["2DGS", "Mesh2Splat"] if goal in ("geometry", "printing") else ["3DGS", "Mesh2Splat"]
    note = ("3D printing needs a mesh, not Gaussians: use --to mesh; this is the geometry-first 3DGS route."
            if goal == "printing" else "")
    checks = ["off_surface", "thickness", "floaters", "sh_overfit", "coverage"] + (["faceting"] if source == "cad" else [])
    graph = "cad_to_gaussians_parts" if source == "cad" else "mesh_to_gaussians"
    return Route(steps, methods, checks, graph, note)


def _route_to_mesh(source: str, goal: str) -> Route:
    if source == "cad":
        steps = _load(source) + [Step("diagnose.faceting", "check facet angles against the analytic CAD normals")]
        if goal == "printing":
            steps += [Step("diagnose.mesh", "holes / non-manifold / fragments must be zero"),
                      Step("mesh.export_glb", "export with part names; re-read and check the labels")]
        return Route(steps, [], ["faceting", "holes", "non_manifold"], None,
                     "Tessellation is exact up to its tolerance; no graph needed beyond the first nodes of "
                     "mesh_to_gaussians.")
    if source == "mesh":
        steps = _load(source) + [Step("diagnose.mesh", "measure holes, non-manifold edges, fragments"),
                                 Step("repair.remove_small_components", "drop floating fragments",
                                      {"min_area_fraction": "0.01"}),
                                 Step("repair.remove_non_manifold", "split / drop faces at non-manifold edges"),
                                 Step("repair.close_holes", "fill boundary loops", {"max_hole_edges": "1000"})]
        if goal == "printing":
            steps.append(Step("repair.watertight", "guarantee a closed manifold for slicing", {"method": "auto"}))
        return Route(steps, [], ["holes", "non_manifold", "mesh_fragments"], None)
    if source == "points":
        if goal in ("speed", "appearance"):
            return Route(_load(source) + [Step("extract.ball_pivoting", "interpolates the samples, keeps sharp edges",
                                               {"radius": "None = from the sample spacing"})],
                         ["Ball-Pivoting", "Poisson"], ["holes", "non_manifold"], None)
        return Route(_load(source) + [Step("extract.poisson", "watertight surface from the oriented points",
                                           {"source": "centers", "depth": "10", "trim_quantile": "0.1"}),
                                      Step("repair.close_holes", "close leftovers")],
                     ["Poisson", "Ball-Pivoting"], ["holes", "non_manifold", "mesh_fragments"], None)
    if source == "images":
        if (sdf := sdf_route(source, goal, Route, Step, _load(source))) is not None:  # fit.sdf (issue 22)
            return sdf
        return Route(_load(source) + [_fit("geometry")] + _to_mesh(goal),
                     ["2DGS", "TSDF-3DGS", "NeuS2", "2D-SuGaR"], ["coverage", "holes", "mesh_fragments", "non_manifold"],
                     "gaussians_to_mesh", "Fit first (fit.gaussians with surfels), then run gaussians_to_mesh.")
    methods = {"speed": ["Marching Gaussians", "TSDF-3DGS"], "printing": ["SuGaR", "Poisson-3DGS"]}.get(
        goal, ["TSDF-3DGS", "2DGS", "SuGaR"])
    steps = _load(source) + [Step("diagnose.gaussians", "prune floaters / flatten thick Gaussians before extraction")] + _to_mesh(goal)
    if goal == "deformation":
        steps += [Step("gaussians.bind_to_mesh", "bind the Gaussians to the extracted mesh to deform both")]
    return Route(steps, methods, ["floaters", "thickness", "holes", "mesh_fragments", "non_manifold"], "gaussians_to_mesh")


def _route_to_brep(source: str, goal: str) -> Route:
    if source == "cad":
        return Route(_load(source)[:1] + [Step("cad.save_step", "the CadModel already is a B-rep; re-export, "
                                               "re-read and check the part names")], [], [], None,
                     "No conversion needed.")
    pre: list[Step] = _load(source)
    if source == "3dgs":
        pre += _to_mesh("geometry")
    elif source == "images":
        pre += [_fit("geometry")] + _to_mesh("geometry")
    elif source == "points":
        pre += [Step("extract.poisson", "a mesh to sample from", {"source": "centers", "depth": "10"})]
    pre += [Step("reverse.mesh_samples", "dense samples with normals and face ids for fitting", {"n": "60000"})]
    methods = ["RANSAC", "BrepGaussian"] if source == "images" else ["RANSAC"]
    return Route(pre + _REVERSE, methods, ["non_manifold", "holes", "faceting"] if source == "mesh" else
                 ["floaters", "non_manifold", "holes"], "cad_reverse",
                 "BrepGaussian (images -> B-rep directly) is not implemented; this chains a mesh and RANSAC."
                 if source == "images" else "")


def _route_to_images(source: str, goal: str) -> Route:
    if source in ("cad", "mesh"):
        steps = _load(source) + [_ORBIT, _GT, Step("render.save_images", "PNG + transforms.json, NeRF-synthetic layout")]
        return Route(steps, [], ["coverage"], None, "Ground-truth renders; these are also the targets for --to 3dgs.")
    if source == "points":
        return Route(_load(source) + [_INIT, _ORBIT, Step("render.gaussians", "splat the samples"),
                                      Step("render.save_images", "PNG + transforms.json")], ["Mesh2Splat"], ["coverage"], None)
    if source == "images":
        return Route(_load(source) + [_fit(goal), _ORBIT, Step("render.gaussians", "novel views"),
                                      Step("render.save_images", "PNG + transforms.json")], ["3DGS"],
                     ["coverage", "floaters"], None)
    return Route(_load(source) + [Step("diagnose.gaussians", "floaters show up in novel views"), _ORBIT,
                                  Step("render.gaussians", "tile rasteriser, SH degree as stored",
                                       {"mode": "3dgs (surfel for depth/normal)"}),
                                  Step("render.save_images", "PNG + transforms.json")], ["3DGS"], ["floaters", "sh_overfit"], None)


_CLASS_WORD = {"very_high": "Very high", "high": "High", "medium_high": "Medium-high", "medium": "Medium", "low": "Low",
               "not_applicable": "n/a", "unknown": "unknown"}
_SPEED_WORD = {"realtime": "real-time", "fast": "seconds to a minute", "medium": "minutes", "slow": "tens of minutes to hours",
               "offline": "hours or more", "not_applicable": "n/a", "unknown": "unknown"}


def recommend(source: str, target: str, goal: str) -> str:
    """The "Conversion Recommendation" for turning ``source`` into ``target`` with ``goal`` (Markdown-ish text)."""
    _validate(source, target, goal)
    route = _route(source, target, goal)
    db = load_methods()
    methods: list[Method] = [find_method(n, db) for n in route.methods]
    lines = [f"## {_LABEL[source].split(' (')[0]} -> {_LABEL.get(target, target)} Conversion Recommendation", "",
             f"### Input: {_LABEL[source]}", f"### Output Goal: {_LABEL.get(target, target)}, {_GOAL_TEXT[goal]}", ""]
    if route.note:
        lines += [f"Note: {route.note}", ""]
    lines.append("### Recommended Pipeline")
    for i, s in enumerate(route.steps, 1):
        lines.append(f"{i}. {s.op} - {s.why}")
    lines.append("")
    if methods:
        lines.append("Methods followed: " + "; ".join(
            f"{m.name} ({m.venue_text}, {'implemented by ' + m.implemented_by if m.implemented else 'not implemented'})"
            for m in methods))
        lines.append("")
    lines.append("### Expected Quality")
    if methods:
        m = methods[0]
        lines += [f"- Geometric accuracy: {_CLASS_WORD[m.quality_class]} ({m.name})",
                  f"- Rendering fidelity: {_CLASS_WORD[m.rendering_quality]} ({m.name})",
                  f"- Processing time: {m.processing_time if m.processing_time != 'unknown' else _SPEED_WORD[m.speed_class]}"]
    else:
        lines += ["- Geometric accuracy: exact up to the tessellation / repair tolerance",
                  "- Rendering fidelity: as the source", "- Processing time: seconds"]
    lines += ["", "### Key Parameters"]
    params = [(s.op, k, v) for s in route.steps for k, v in s.params.items()]
    if params:
        lines += [f"- {op}: {k} = {v}" for op, k, v in params]
    else:
        lines.append("- (defaults; every length default is relative to the scene's bbox)")
    lines += ["", "### Potential Issues & Mitigations"]
    for i, c in enumerate(route.checks, 1):
        r = RULES[c]
        lines.append(f"{i}. {r.symptom} ({r.op} fires when {r.fires_when}) -> {r.immediate_fix} Proper: {r.proper_fix}")
    for m in methods[:1]:
        lines.append(f"{len(route.checks) + 1}. Known weaknesses of {m.name}: {'; '.join(m.weaknesses)}")
    lines += ["", "### Graph"]
    lines.append(f"graphs/{route.graph}.yaml  (splatbridge run {route.graph})" if route.graph else
                 "No shipped graph runs this route end to end; chain the ops above.")
    return "\n".join(lines) + "\n"


def _lc(text: str) -> str:
    text = text.rstrip(".")
    return text[:1].lower() + text[1:]


def _rank_word(value: str, order: tuple[str, ...]) -> int:
    return order.index(value) if value in order else len(order)


def compare(method_a: str, method_b: str) -> str:
    """The "Method A vs Method B" table from methods.yaml, with a recommendation and its reason."""
    from .methods import QUALITY_CLASSES, SPEED_CLASSES

    db = load_methods()
    a, b = find_method(method_a, db), find_method(method_b, db)
    task = "/".join(sorted(set(a.output) & set(b.output))) or f"{'/'.join(a.output)} vs {'/'.join(b.output)}"
    rows = [
        ("Venue", a.venue_text, b.venue_text),
        ("Input -> output", f"{', '.join(a.input)} -> {', '.join(a.output)}", f"{', '.join(b.input)} -> {', '.join(b.output)}"),
        ("Geometry quality", _CLASS_WORD[a.quality_class], _CLASS_WORD[b.quality_class]),
        ("Rendering quality", _CLASS_WORD[a.rendering_quality], _CLASS_WORD[b.rendering_quality]),
        ("Rendering speed", _SPEED_WORD[a.rendering_speed], _SPEED_WORD[b.rendering_speed]),
        ("Processing time", a.processing_time if a.processing_time != "unknown" else _SPEED_WORD[a.speed_class],
         b.processing_time if b.processing_time != "unknown" else _SPEED_WORD[b.speed_class]),
        ("Implementation difficulty", a.difficulty, b.difficulty),
        ("In splatbridge", a.implemented_by, b.implemented_by),
    ]
    w0 = max(len(r[0]) for r in rows)
    wa = min(48, max(len(a.name), *(len(r[1]) for r in rows)))
    wb = min(48, max(len(b.name), *(len(r[2]) for r in rows)))

    def cell(t: str, w: int) -> str:
        return t if len(t) <= w else t[: w - 3] + "..."

    out = [f"## {a.name} vs {b.name} for {task}", "",
           f"| {'Dimension'.ljust(w0)} | {a.name.ljust(wa)} | {b.name.ljust(wb)} |",
           f"|{'-' * (w0 + 2)}|{'-' * (wa + 2)}|{'-' * (wb + 2)}|"]
    out += [f"| {r[0].ljust(w0)} | {cell(r[1], wa).ljust(wa)} | {cell(r[2], wb).ljust(wb)} |" for r in rows]
    for m in (a, b):
        out += ["", f"{m.name}: best for {m.best_for[0].lower() + m.best_for[1:]}",
                f"  strengths: {'; '.join(m.strengths)}", f"  weaknesses: {'; '.join(m.weaknesses)}"]
    qa, qb = _rank_word(a.quality_class, QUALITY_CLASSES), _rank_word(b.quality_class, QUALITY_CLASSES)
    ra, rb = _rank_word(a.rendering_quality, QUALITY_CLASSES), _rank_word(b.rendering_quality, QUALITY_CLASSES)
    sa, sb = _rank_word(a.speed_class, SPEED_CLASSES), _rank_word(b.speed_class, SPEED_CLASSES)
    score_a = (qa < qb) + (ra < rb) + (sa < sb) + (a.implemented and not b.implemented)
    score_b = (qb < qa) + (rb < ra) + (sb < sa) + (b.implemented and not a.implemented)
    if score_a == score_b:
        verdict = (f"### Recommendation: depends on the goal - {a.name} for {_lc(a.best_for)}; "
                   f"{b.name} for {_lc(b.best_for)}")
    else:
        win, lose = (a, b) if score_a > score_b else (b, a)
        why = []
        if _rank_word(win.quality_class, QUALITY_CLASSES) < _rank_word(lose.quality_class, QUALITY_CLASSES):
            why.append(f"better geometry ({_CLASS_WORD[win.quality_class]} vs {_CLASS_WORD[lose.quality_class]})")
        if _rank_word(win.rendering_quality, QUALITY_CLASSES) < _rank_word(lose.rendering_quality, QUALITY_CLASSES):
            why.append(f"better rendering ({_CLASS_WORD[win.rendering_quality]} vs {_CLASS_WORD[lose.rendering_quality]})")
        if _rank_word(win.speed_class, SPEED_CLASSES) < _rank_word(lose.speed_class, SPEED_CLASSES):
            why.append(f"faster ({_SPEED_WORD[win.speed_class]} vs {_SPEED_WORD[lose.speed_class]})")
        if win.implemented and not lose.implemented:
            why.append(f"implemented here ({win.implemented_by})")
        verdict = f"### Recommendation: {win.name} because it is " + ", ".join(why) + \
                  f" - unless you need {_lc(lose.best_for)}"
    return "\n".join(out + ["", verdict]) + "\n"
