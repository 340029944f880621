"""gaussians nodes: initialisation from surfaces, INRIA 3DGS PLY files, MaGS-style mesh binding."""

from . import binding, frames, initialize, ply, sh  # noqa: F401  (importing registers the ops)
from . import points  # noqa: F401  (gaussians.from_points, gaussians.from_masks)
from .binding import bind_to_mesh, bind_to_mesh_fn, follow_mesh, follow_mesh_fn, topology_digest
from .frames import face_frames, matrices_to_quats, quats_to_matrices, tangent_frames
from .initialize import from_mesh_faces, from_samples, from_samples_fn, from_vertices, sh_from_colors
from .ply import load_ply, save_ply, save_ply_fn
from .sh import rotate_sh, sh_basis

__all__ = ["from_samples", "from_samples_fn", "from_mesh_faces", "from_vertices", "sh_from_colors", "save_ply",
           "save_ply_fn", "load_ply", "bind_to_mesh", "bind_to_mesh_fn", "follow_mesh", "follow_mesh_fn",
           "topology_digest", "rotate_sh", "sh_basis", "tangent_frames", "face_frames", "quats_to_matrices", "matrices_to_quats"]
