"""Artifact readers name the file and the problem (InputError), never a bare KeyError or a silent fallback:
SurfaceSamples.load with a missing PLY property, read_gaussians_ply with a bad part-names comment."""

import json

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

from splatbridge.artifacts.gaussians import Gaussians, read_gaussians_ply
from splatbridge.artifacts.samples import SurfaceSamples
from splatbridge.errors import InputError


def _samples(n=10, parts=2):
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return SurfaceSamples(rng.normal(size=(n, 3)), normals, np.arange(n) % parts, np.arange(n), np.full(n, 0.1),
                          part_names=[f"p{i}" for i in range(parts)])


def test_samples_round_trip_then_missing_property_names_file_and_property(tmp_path):
    s = _samples()
    s.save(tmp_path)
    back = SurfaceSamples.load(tmp_path)
    np.testing.assert_allclose(back.points, s.points)
    assert back.part_names == ["p0", "p1"]
    v = PlyData.read(str(tmp_path / "samples.ply"), mmap=False)["vertex"].data
    from numpy.lib.recfunctions import repack_fields

    keep = [n for n in v.dtype.names if n != "spacing"]
    PlyData([PlyElement.describe(repack_fields(v[keep]), "vertex")], text=False).write(str(tmp_path / "samples.ply"))
    with pytest.raises(InputError, match=r"samples\.ply: missing PLY vertex properties \['spacing'\]"):
        SurfaceSamples.load(tmp_path)


def _gaussians_ply(tmp_path, parts=3):
    n = 6
    g = Gaussians(np.zeros((n, 3), np.float32) + np.arange(n)[:, None], np.full((n, 3), -2.0, np.float32),
                  np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)), np.zeros(n, np.float32),
                  np.zeros((n, 1, 3), np.float32), np.arange(n, dtype=np.int32) % parts)
    g.part_names = ["base", "arm", "tool"][:parts]
    g.save(tmp_path)
    return next(tmp_path.glob("*.ply"))


def _set_comment(path, text):
    ply = PlyData.read(str(path), mmap=False)  # rewritten in place below
    ply.comments = [c for c in ply.comments if not c.startswith("splatbridge_part_names")] + (
        [f"splatbridge_part_names {text}"] if text is not None else [])
    ply.write(str(path))


def test_gaussians_part_names_read_back(tmp_path):
    assert read_gaussians_ply(_gaussians_ply(tmp_path)).part_names == ["base", "arm", "tool"]


def test_gaussians_without_the_comment_get_generated_names(tmp_path):
    path = _gaussians_ply(tmp_path)
    _set_comment(path, None)  # another tool's PLY: no names stored, none invented beyond part0..
    assert read_gaussians_ply(path).part_names == ["part0", "part1", "part2"]


@pytest.mark.parametrize("text, message", [
    ("[not json", "is not JSON"),
    (json.dumps({"a": 1}), "must be a JSON list of strings"),
    (json.dumps(["base", 3, "tool"]), "must be a JSON list of strings"),
    (json.dumps(["base", "arm"]), r"names 2 part\(s\), but part_id goes up to 2"),
])
def test_gaussians_bad_part_names_comment_is_an_input_error(tmp_path, text, message):
    path = _gaussians_ply(tmp_path)
    _set_comment(path, text)
    with pytest.raises(InputError, match=message) as e:
        read_gaussians_ply(path)
    assert str(path) in str(e.value)
