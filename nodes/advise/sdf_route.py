"""The SDF route of `splatbridge recommend`: posed images -> watertight, smooth mesh when time is available
(goal ``printing``): fit.sdf (NeuS2-style, methods.yaml) -> extract.marching_cubes, graphs/sdf.yaml."""

from __future__ import annotations


def sdf_route(source: str, goal: str, route_cls, step_cls, load_steps):
    """The Route for (source, mesh, goal) through fit.sdf, or None where another route is better."""
    if source != "images" or goal != "printing":
        return None
    steps = load_steps + [
        step_cls("fit.sdf", "NeuS volume rendering of a hash-grid SDF (Eikonal, occupancy-grid sampling); "
                 "a closed surface by construction, smooth where the views are", {
                     "steps": "3000 (minutes on 2 CPU cores at 128², 24 views)", "init": "sphere, or gaussians",
                     "depth_weight": "1.0 when the renders have depth", "volume_resolution": "256"}),
        step_cls("extract.marching_cubes", "zero level set of the SDF Volume at the chosen resolution",
                 {"resolution": "256-512", "keep_components": "1"}),
        step_cls("diagnose.mesh", "holes / non-manifold / fragments must be zero")]
    return route_cls(steps, ["NeuS2", "2DGS", "TSDF-3DGS"], ["coverage", "holes", "mesh_fragments", "non_manifold"],
                     "sdf", "SDF reconstruction takes minutes of CPU; for speed use fit.gaussians + extract.tsdf.")
