"""Every export op writes atomically: a missing or blocked parent, a path that is a folder, or a write that
fails half-way (full disk) gives one clear error naming the path and leaves no partial or temp file."""

import errno
import os

import numpy as np
import pytest

from splatbridge.artifacts import Cameras, Gaussians, Mesh
from splatbridge.errors import SplatbridgeError

ROOT_USER = hasattr(os, "geteuid") and os.geteuid() == 0


def _mesh():
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=1, radius=5.0)
    return Mesh(np.asarray(s.vertices), np.asarray(s.faces))


def _cad():
    from build123d import Box

    from splatbridge.artifacts import CadModel

    return CadModel([Box(10, 20, 30)], ["box"], [[0.2, 0.4, 0.6]])


def _gaussians():
    rng = np.random.default_rng(3)
    return Gaussians(rng.normal(size=(30, 3)), rng.normal(size=(30, 3)) - 3, rng.normal(size=(30, 4)),
                     rng.normal(size=30), rng.normal(size=(30, 1, 3)))


def _cameras():
    w2c = np.tile(np.eye(4), (2, 1, 1))
    w2c[:, 2, 3] = 20.0
    return Cameras(w2c, 20.0, 20.0, 8.0, 8.0, 16, 16, ["a.png", "b.png"])


def _renders():
    from splatbridge.nodes.render.mesh_render import render_mesh

    return render_mesh(_mesh(), _cameras(), threads=1)


def _save_step(path):
    from splatbridge.nodes.cad.step import save_step

    save_step(_cad(), path=str(path))


def _export_glb(path):
    from splatbridge.nodes.mesh.io import export_glb

    export_glb(_mesh(), path=str(path))


def _save_ply(path):
    from splatbridge.nodes.gaussians.ply import save_ply

    save_ply(_gaussians(), path=str(path))


def _save_cameras(path):
    from splatbridge.nodes.cameras.io import save

    save(_cameras(), path=str(path))


def _save_images(path):
    from splatbridge.nodes.render.images import save_images

    save_images(_renders(), path=str(path), n_points=50)


# op -> (writer, file name; folder outputs have no suffix)
OPS = {"cad.save_step": (_save_step, "out.step"), "mesh.export_glb": (_export_glb, "out.glb"),
       "gaussians.save_ply": (_save_ply, "out.ply"), "cameras.save": (_save_cameras, "out_cams"),
       "render.save_images": (_save_images, "out_images")}
FOLDER_OUTPUT = {"cameras.save", "render.save_images"}


def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _expect_clean_error(fn, path, root, before):
    with pytest.raises(Exception) as ei:
        fn(path)
    exc = ei.value
    assert isinstance(exc, SplatbridgeError), f"{type(exc).__module__}.{type(exc).__name__}: {exc}"
    msg = str(exc)
    assert path.name in msg or str(path.parent) in msg, msg
    assert _files(root) == before, "left behind: " + ", ".join(sorted(set(_files(root)) - set(before)))
    return msg


@pytest.mark.parametrize("op", list(OPS))
def test_export_writes_then_path_problems(tmp_path, op):
    fn, name = OPS[op]
    fn(tmp_path / name)  # the happy path works and leaves only its output
    assert [f for f in _files(tmp_path) if ".tmp" in f or "/." in f or f.startswith(".")] == []

    blocker = tmp_path / "blocker"
    blocker.write_text("a regular file where a folder should be")
    before = _files(tmp_path)
    _expect_clean_error(fn, blocker / name, tmp_path, before)          # parent is a file
    _expect_clean_error(fn, blocker / "deeper" / name, tmp_path, before)  # ...further up


@pytest.mark.parametrize("op", [op for op in OPS if op not in FOLDER_OUTPUT])
def test_export_path_is_a_folder(tmp_path, op):
    fn, name = OPS[op]
    d = tmp_path / f"dir_{name}"
    d.mkdir()
    _expect_clean_error(fn, d, tmp_path, _files(tmp_path))


@pytest.mark.parametrize("op", list(OPS))
def test_export_missing_parent(tmp_path, op):
    """A missing parent folder is either created (folder outputs, GLB) or a clear error, never a traceback."""
    fn, name = OPS[op]
    target = tmp_path / "new" / "sub" / name
    try:
        fn(target)
    except SplatbridgeError as exc:
        assert "new" in str(exc) and _files(tmp_path) == [], str(exc)
    except Exception as exc:  # pragma: no cover - the failure this test exists to catch
        pytest.fail(f"{op}: {type(exc).__module__}.{type(exc).__name__}: {exc}")
    else:
        assert target.exists()


@pytest.mark.skipif(ROOT_USER, reason="root ignores directory permissions")
@pytest.mark.parametrize("op", list(OPS))
def test_export_read_only_folder(tmp_path, op):
    fn, name = OPS[op]
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _expect_clean_error(fn, ro / name, tmp_path, _files(tmp_path))
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("op", list(OPS))
def test_export_full_disk_leaves_nothing(tmp_path, op, monkeypatch):
    fn, name = OPS[op]
    (tmp_path / "keep").mkdir()
    fn(tmp_path / "keep" / name)  # a good earlier export: a failed overwrite must leave it intact
    before = _files(tmp_path)
    content = {f: (tmp_path / f).read_bytes() for f in before if (tmp_path / f).is_file()}

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    msg = _expect_clean_error(fn, tmp_path / "keep" / name, tmp_path, before)
    assert "No space left" in msg, msg
    assert {f: (tmp_path / f).read_bytes() for f in before if (tmp_path / f).is_file()} == content
