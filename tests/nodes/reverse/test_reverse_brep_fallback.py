"""reverse.brep when OCP General Fuse fails: the offending faces are found by bisection and dropped, the rest
is sewn, info names what was dropped and why; invalid input is still an InputError naming the input."""

import numpy as np
import pytest

from splatbridge import InputError, NodeError
from splatbridge.artifacts import Primitives
from splatbridge.nodes.cad import build_template, tessellate
from splatbridge.nodes.reverse import brep as brep_mod
from splatbridge.nodes.reverse.brep import FuseFailed, brep, fusible_subset
from splatbridge.nodes.reverse.prefilter import mesh_samples
from splatbridge.nodes.reverse.primitives import primitives


def _fake_fuse(bad_alone=(), bad_pairs=()):
    calls = []

    def fuse(faces, fuzzy):
        calls.append(sorted(faces))
        s = set(faces)
        if any(b in s for b in bad_alone) or any(a in s and b in s for a, b in bad_pairs):
            raise FuseFailed("IsDone() is false")
        return None, None

    return fuse, calls


def test_bisection_drops_exactly_the_offending_faces():
    faces = list(range(16))
    fuse, calls = _fake_fuse(bad_alone=[11], bad_pairs=[(2, 9)])  # 9 fails only next to 2 (kept first)
    kept, dropped, n = fusible_subset(faces, faces, 0.0, fuse=fuse)
    assert sorted(dropped) == [9, 11] and sorted(kept) == [k for k in faces if k not in (9, 11)]
    assert n == len(calls) <= 2 * 2 * int(np.ceil(np.log2(16))) + 2  # O(k log n), not n^2
    fuse, _ = _fake_fuse()
    assert fusible_subset(faces, faces, 0.0, fuse=fuse)[:2] == (faces, {})  # nothing bad: nothing dropped
    fuse, calls = _fake_fuse(bad_alone=[15])
    kept, dropped, n = fusible_subset(faces, faces, 0.0, fuse=fuse, max_calls=3)  # search cut short
    assert n == 3 and kept == list(range(12))  # 0-7 and 8-11 fused; then the 3 tries are spent
    assert sorted(dropped) == [12, 13, 14, 15] and all(w.startswith("not tried") for w in dropped.values())


@pytest.fixture(scope="module")
def cone_fit():
    mesh = tessellate(build_template("cone"))
    samples = mesh_samples(mesh, n=6000, seed=1)
    prim = primitives(samples, seed=0)
    assert sorted(it["type"] for it in prim.items) == ["cone", "plane"]
    return samples, prim


def test_brep_survives_general_fuse_failing_at_every_fuzzy_value(cone_fit, monkeypatch):
    """issue 14: `reverse.brep: OCP General Fuse of the primitive faces failed` killed the bridge."""
    samples, prim = cone_fit
    real = brep_mod.general_fuse
    plane = next(k for k, it in enumerate(prim.items) if it["type"] == "plane")

    def fuse(faces, fuzzy, cpu_budget_s=None):  # OCP fails whenever the base disk takes part
        if len(faces) > 1 and any(brep_mod._surface_type(f) == "plane" for f in faces):
            raise FuseFailed("IsDone() is false")
        return real(faces, fuzzy, cpu_budget_s)

    monkeypatch.setattr(brep_mod, "general_fuse", fuse)
    b = brep(prim, samples, cells=False)  # the General Fuse path (the cell complex would close it first)
    info = b.info
    assert info["is_valid"] and not info["is_solid"] and info["n_faces"] == 1
    assert info["surface_types"] == ["cone"]
    assert len(info["fuse_failures"]) == 3  # every fuzzy value tried on all faces
    assert all("2 faces: IsDone() is false" in f for f in info["fuse_failures"])
    (d,) = info["dropped_primitives"]
    assert d["primitive"] == plane and d["type"] == "plane" and d["n_inliers"] == len(prim.items[plane]["inliers"])
    assert d["why"].startswith("OCP General Fuse fails when this face joins the 1 kept face(s): IsDone() is false")
    assert f"#{plane} plane" in info["why_not_solid"] and info["n_primitives"] == 2


def test_brep_without_failures_reports_nothing_dropped(cone_fit):
    samples, prim = cone_fit
    info = brep(prim, samples).info
    assert info["is_solid"] and info["dropped_primitives"] == [] and info["fuse_failures"] == []


def test_brep_fails_only_when_no_face_can_be_kept(cone_fit, monkeypatch):
    samples, prim = cone_fit

    def never(faces, fuzzy, cpu_budget_s=None):
        raise FuseFailed("IsDone() is false")

    monkeypatch.setattr(brep_mod, "general_fuse", never)  # even a single face (cannot happen with OCP)
    with pytest.raises(NodeError, match="failed at every fuzzy value, and on every subset tried"):
        brep(prim, samples, cells=False)


def test_brep_invalid_input_names_the_input(cone_fit):
    samples, prim = cone_fit
    with pytest.raises(InputError, match="input 'primitives' is empty"):
        brep(Primitives([], prim.n_points), samples)
    items = [dict(it, params=dict(it["params"])) for it in prim.items]
    key = next(k for k, v in items[0]["params"].items() if isinstance(v, (int, float)))
    items[0]["params"][key] = float("nan")
    with pytest.raises(InputError, match=rf"input 'primitives': primitive 0 \({items[0]['type']}\) has non-finite {key}"):
        brep(Primitives(items, prim.n_points), samples)
    bad = mesh_samples(tessellate(build_template("cone")), n=6000, seed=1)
    bad.points[[3, 7]] = np.nan  # past the artifact's own check, as a plugin could hand it over
    with pytest.raises(InputError, match="input 'samples': 2 of 6000 points are NaN or infinite"):
        brep(prim, bad)


def _cone_faces(cone_fit):
    samples, prim = cone_fit
    P = samples.points
    return [brep_mod.primitive_face(it, P[np.asarray(it["inliers"])], 5.0) for it in prim.items]


def test_budgeted_fuse_in_a_child_matches_the_in_process_fuse(cone_fit):
    faces = _cone_faces(cone_fit)
    here, _ = brep_mod.general_fuse(faces, 1e-3)
    there, shape = brep_mod.general_fuse(faces, 1e-3, cpu_budget_s=60)
    assert [len(f) for f in there] == [len(f) for f in here] and sum(map(len, here)) > len(faces)
    assert sum(brep_mod._area(f) for fl in there for f in fl) == pytest.approx(sum(brep_mod._area(f) for fl in here for f in fl), rel=1e-9)


def test_budgeted_fuse_overrun_and_crash_are_failures(cone_fit, monkeypatch):
    import os
    import signal

    faces = _cone_faces(cone_fit)

    def spin(faces, fuzzy):  # runs in the forked child: burns CPU until RLIMIT_CPU stops it
        while True:
            pass

    monkeypatch.setattr(brep_mod, "_fuse_in_process", spin)
    with pytest.raises(FuseFailed, match=r"did not finish within its budget of 1 CPU s"):
        brep_mod.general_fuse(faces, 1e-3, cpu_budget_s=1)

    def crash(faces, fuzzy):
        os.kill(os.getpid(), signal.SIGSEGV)

    monkeypatch.setattr(brep_mod, "_fuse_in_process", crash)
    with pytest.raises(FuseFailed, match=r"crashed \(SIGSEGV\)"):
        brep_mod.general_fuse(faces, 1e-3, cpu_budget_s=5)
