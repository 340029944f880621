"""Headless Chromium over the DevTools protocol (websockets, no new packages): load a page, collect console
errors and uncaught exceptions, take a screenshot. Shared by the viewer and report browser tests.

Chromium comes from the Debian package. If it is missing, ``find_chromium`` installs it when running as root
with apt-get available, else fails with the command to run; it never skips.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np

INSTALL = "apt-get update && apt-get install -y chromium"
# the network is closed: without these Chromium floods refused connections; WebGL runs on SwiftShader
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--disable-extensions", "--mute-audio", "--hide-scrollbars",
         "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--remote-debugging-port=0", "--remote-allow-origins=*"]


def find_chromium() -> str:
    import pytest

    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    if os.geteuid() == 0 and shutil.which("apt-get"):
        r = subprocess.run(["bash", "-c", f"{INSTALL} >/dev/null 2>&1"], timeout=900,
                           env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"})
        p = shutil.which("chromium")
        if r.returncode == 0 and p:
            return p
        pytest.fail(f"Chromium is missing and installing it failed (exit {r.returncode}); run: {INSTALL}")
    pytest.fail(f"Chromium is missing; install it with: sudo sh -c '{INSTALL}'")


class Page:
    """One Chromium process with one page, driven over its DevTools websocket."""

    def __init__(self, width: int = 1280, height: int = 800):
        from websockets.sync.client import connect

        self.profile = tempfile.mkdtemp(prefix="chromium-profile-")
        self.proc = subprocess.Popen([find_chromium(), *FLAGS, f"--user-data-dir={self.profile}",
                                      f"--window-size={width},{height}", "about:blank"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.stderr: list[str] = []
        port = self._devtools_port()
        targets = []
        for _ in range(100):
            targets = [t for t in json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5).read())
                       if t.get("type") == "page"]
            if targets:
                break
            time.sleep(0.1)
        self.ws = connect(targets[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=30)
        self._id = 0
        self.events: list[dict] = []
        for m in ("Page.enable", "Runtime.enable", "Log.enable"):
            self.call(m)
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)

    def _devtools_port(self) -> int:
        deadline = time.time() + 60
        found = {}

        def read():
            for line in self.proc.stderr:
                self.stderr.append(line)
                m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
                if m and "port" not in found:
                    found["port"] = int(m.group(1))

        threading.Thread(target=read, daemon=True).start()
        while time.time() < deadline and "port" not in found:
            if self.proc.poll() is not None:
                raise RuntimeError("Chromium exited at startup:\n" + "".join(self.stderr[-30:]))
            time.sleep(0.05)
        if "port" not in found:
            raise RuntimeError("Chromium printed no DevTools port in 60 s:\n" + "".join(self.stderr[-30:]))
        return found["port"]

    def call(self, method: str, timeout: float = 60, **params) -> dict:
        self._id += 1
        my = self._id
        self.ws.send(json.dumps({"id": my, "method": method, "params": params}))
        deadline = time.time() + timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.time())))
            if msg.get("id") == my:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def pump(self, seconds: float) -> None:
        """Collect events for ``seconds`` (the page keeps running meanwhile)."""

        deadline = time.time() + seconds
        while time.time() < deadline:
            try:
                msg = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.time())))
            except TimeoutError:
                break
            if "method" in msg:
                self.events.append(msg)

    def goto(self, url: str, timeout: float = 90) -> None:
        self.call("Page.navigate", url=url)
        deadline = time.time() + timeout
        while not any(e["method"] == "Page.loadEventFired" for e in self.events):
            if time.time() > deadline:
                raise TimeoutError(f"{url}: no load event in {timeout} s")
            self.pump(0.2)

    def evaluate(self, expression: str):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression!r}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 60, poll: float = 0.5):
        deadline = time.time() + timeout
        while time.time() < deadline:
            v = self.evaluate(expression)
            if v:
                return v
            self.pump(poll)
        raise TimeoutError(f"{expression!r} stayed falsy for {timeout} s")

    def screenshot(self) -> np.ndarray:
        from PIL import Image

        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and error-level log entries, as text."""
        out = []
        for e in self.events:
            p = e.get("params", {})
            if e["method"] == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console.error: " + " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
            elif e["method"] == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                out.append("exception: " + str(d.get("exception", {}).get("description") or d.get("text")))
            elif e["method"] == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(f"log: {p['entry'].get('text')} ({p['entry'].get('url', '')})")
        return out

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


def region_stats(img: np.ndarray, rect: dict | None = None) -> dict:
    """Pixel variance (grey levels 0-255) and the share of saturated (coloured) pixels in a page region."""
    a = img
    if rect:
        x0, y0 = max(0, int(rect["x"])), max(0, int(rect["y"]))
        a = img[y0:y0 + int(rect["height"]), x0:x0 + int(rect["width"])]
    a = a.astype(np.float64)
    grey = a.mean(-1)
    sat = a.max(-1) - a.min(-1)
    return {"variance": float(grey.var()), "coloured_fraction": float((sat > 40).mean()), "shape": a.shape}


def save_artefact(img: np.ndarray, name: str) -> Path:
    """Keep a screenshot as a test artefact: $SPLATBRIDGE_TEST_ARTEFACTS (default test-artefacts/ in the repo)."""
    from PIL import Image

    root = Path(os.environ.get("SPLATBRIDGE_TEST_ARTEFACTS", Path(__file__).resolve().parents[3] / "test-artefacts"))
    root.mkdir(parents=True, exist_ok=True)
    p = root / name
    Image.fromarray(img).save(p)
    return p
