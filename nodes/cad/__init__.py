"""cad nodes: parametric CAD templates, STEP I/O, tessellation with CAD ground truth and
exact-vs-mesh properties. Importing this package registers the ops (docs/cad.md).

Plain functions for other areas: ``build_template(name, **options) -> CadModel``,
``tessellate(model, tolerance=..., angular_tolerance=...) -> Mesh``, ``properties(model, mesh=None)``.
"""

from . import step  # noqa: F401  (cad.load_step, cad.save_step)
from .properties import properties, shape_properties  # noqa: F401  (cad.properties)
from .templates import TEMPLATES, build_template, template_options  # noqa: F401  (cad.template)
from .tessellate import DEFAULT_ANGULAR_TOLERANCE, DEFAULT_TOLERANCE_MM, tessellate  # noqa: F401  (cad.tessellate)

__all__ = ["build_template", "template_options", "TEMPLATES", "tessellate", "properties", "shape_properties",
           "DEFAULT_TOLERANCE_MM", "DEFAULT_ANGULAR_TOLERANCE"]
