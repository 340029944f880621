"""`splatbridge view` as a person sees it: the CLI serves a tiny run, headless Chromium (SwiftShader WebGL)
loads it; the 3D canvas must show the scene (pixel variance, coloured pixels) and the console stay clean.
The screenshot is kept as a test artefact (test-artefacts/view.png, or $SPLATBRIDGE_TEST_ARTEFACTS)."""

import socket
import subprocess
import sys
import time
from pathlib import Path

import chromium
import pytest
from tiny_run import write_run

# viser 1.1.1's GaussianSplats mesh is frustum-culled with an empty position attribute, so three.js logs this
# once for any splat scene (viser's own example included; see nodes/view/README in the report). Tied to the
# version: on another viser the message counts as an error again and must be looked at.
KNOWN_UPSTREAM = {"1.1.1": ["THREE.BufferGeometry.computeBoundingSphere(): Computed radius is NaN"]}
MIN_VARIANCE = 150.0  # grey-level variance of the canvas; a blank or flat-grey canvas is < 20
MIN_COLOURED = 0.01  # share of saturated pixels: the part colours, frustum images and type colours


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _real_errors(errors: list[str]) -> list[str]:
    import viser

    known = KNOWN_UPSTREAM.get(viser.__version__, [])
    return [e for e in errors if not any(k in e for k in known)]


@pytest.fixture()
def served(tmp_path):
    run = write_run(tmp_path / "run")
    port = _free_port()
    # the console script, as a user runs it (cwd outside the repo: a stale splatbridge.egg-info there would
    # shadow the installed entry points)
    exe = Path(sys.executable).with_name("splatbridge")
    proc = subprocess.Popen([str(exe), "view", str(run), "--port", str(port),
                             "--cache-dir", str(tmp_path / "cache")], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    t0, lines = time.time(), []
    for line in proc.stdout:
        lines.append(line)
        if "splatbridge view: serving" in line:
            break
    else:
        pytest.fail("splatbridge view exited before serving:\n" + "".join(lines))
    assert time.time() - t0 < 60, "".join(lines)
    yield port, line
    proc.terminate()
    proc.wait(10)


def test_view_renders_the_run_in_chromium(served):
    port, ready = served
    assert "10 layers" in ready
    page = chromium.Page(1280, 800)
    try:
        page.goto(f"http://127.0.0.1:{port}/")
        page.wait_for("document.querySelectorAll('canvas').length > 0", timeout=60)
        # the GUI lists every node; wait until the last one's folder is there, then let the frames settle
        page.wait_for("document.body.innerText.includes('held-out view')", timeout=60)
        rect = page.evaluate("(() => { let best = null; for (const c of document.querySelectorAll('canvas')) {"
                             " const r = c.getBoundingClientRect(); if (!best || r.width * r.height > best.width * best.height)"
                             " best = {x: r.x, y: r.y, width: r.width, height: r.height}; } return best; })()")
        rect = {**rect, "width": min(rect["width"], 900)}  # the 3D view left of the control panel
        deadline = time.time() + 45  # viser fades new nodes in; SwiftShader draws a frame in ~0.1-1 s
        while True:
            img = page.screenshot()
            stats = chromium.region_stats(img, rect)
            if stats["variance"] > MIN_VARIANCE and stats["coloured_fraction"] > MIN_COLOURED or time.time() > deadline:
                break
            page.pump(1.0)
        path = chromium.save_artefact(img, "view.png")
        assert stats["variance"] > MIN_VARIANCE, f"canvas looks blank: {stats}, screenshot {path}"
        assert stats["coloured_fraction"] > MIN_COLOURED, f"no coloured geometry drawn: {stats}, screenshot {path}"
        text = page.evaluate("document.body.innerText")
        for label in ("training view", "held-out view", "fit.gaussians", "part filter", "brep", "geometry"):
            assert label in text, f"legend entry {label!r} missing from the GUI"
        errors = _real_errors(page.errors())
        assert not errors, f"console errors: {errors}"
    finally:
        page.close()
