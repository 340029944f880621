"""A second CAD kernel reads reverse.brep's STEP: gmsh (its own OpenCASCADE build) sees our faces and bbox."""

import numpy as np
import pytest
from sbtest import gmsh_read

from splatbridge.nodes.cad import build_template, tessellate
from splatbridge.nodes.reverse.brep import brep
from splatbridge.nodes.reverse.prefilter import mesh_samples
from splatbridge.nodes.reverse.primitives import primitives

pytest.importorskip("gmsh", reason="gmsh is in the test lock (requirements/lock.txt); install it with the lock")

def _ocp_bbox(shape):
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(getattr(shape, "wrapped", shape), box, False, False)
    lo, hi = box.CornerMin(), box.CornerMax()
    return np.array([lo.X(), lo.Y(), lo.Z(), hi.X(), hi.Y(), hi.Z()])


def test_gmsh_opens_brep_step(tmp_path):
    mesh = tessellate(build_template("block_with_hole"))
    samples = mesh_samples(mesh, n=6000, seed=0)
    b = brep(primitives(samples, seed=0), samples)
    files = b.save(tmp_path)
    step = tmp_path / next(f for f in files if f.endswith(".step"))
    g = gmsh_read(step)
    assert g["surfaces"] == b.info["n_faces"], (g, b.info)
    assert g["volumes"] == (1 if b.info["is_solid"] else 0), (g, b.info)
    ours = _ocp_bbox(b.shape)
    diag = float(np.linalg.norm(ours[3:] - ours[:3]))
    np.testing.assert_allclose(g["bbox"], ours, atol=2e-3 * diag)
    # and both agree with the CAD part (60 x 40 x 20 mm block) to the fit's accuracy
    np.testing.assert_allclose(ours[3:] - ours[:3], [60, 40, 20], atol=0.01 * diag)
