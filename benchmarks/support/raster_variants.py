"""Kernel experiments for issue 19 item 3, measured in one process: today's ``nodes/render`` against variants
of its ``kernels.py`` made by text substitution, each loaded as its own temporary package (own Warp module),
interleaved, CPU milliseconds (``time.process_time``) of the 100 k / 512² forward (and backward).

    python benchmarks/support/raster_variants.py [--threads 1] [--reps 11] [--fwd-only] [--no-extras] VARIANT...

Variants (only ``span*`` and ``branchless`` keep every byte; the first render of each variant is compared
with today's: outputs and gradients, ``torch.equal``):

- ``spanN``: per-row conservative x-spans (float64 quadratic, cut widened by 1e-5·κ, 0.01 px + 1e-6
  relative slack) for Gaussian-tile boxes at least N px wide, forward and backward;
- ``branchless``: the extras (normal, median depth, part id) stored without data-dependent branches;
- ``texp``: exp by a 48-entry table of e^(-i/8) and a degree-5 polynomial (max |Δrgb| ~4e-7: changes bytes);
- ``noexp``: α = o·(1 − 0.09 d²) (wrong; an upper bound on what any exp could save, confounded by the
  earlier saturation it causes);
- ``loop``: every pair stops right after the Mahalanobis test (the loop and test alone; no early stop).

It lives in benchmarks/support/ so the benchmark smoke test does not take it for a benchmark. A variant
asserts when the text it patches has moved.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import raster as RB  # noqa: E402

FILES = ("kernels.py", "autograd.py", "reference.py", "surfel_kernels.py", "buffers.py", "threads.py")

SPAN_FUNCS = '''

@wp.func
def _span_thr(q: wp.vec3, thr: float) -> wp.float64:
    a = wp.float64(q[0])
    c = wp.float64(q[2])
    b = wp.float64(q[1])
    return wp.float64(thr) * (wp.float64(1.0) + wp.float64(1.0e-5) * a * c / (a * c - b * b))


@wp.func
def _row_cols(mu_x: float, dy: float, q: wp.vec3, thr2: wp.float64, c0: int, c1: int) -> wp.vec2i:
    a = wp.float64(q[0])
    b = wp.float64(q[1])
    c = wp.float64(q[2])
    y = wp.float64(dy)
    disc = a * thr2 - (a * c - b * b) * y * y
    if disc < wp.float64(0.0):
        return wp.vec2i(c0, c0)
    r = wp.sqrt(disc)
    lo = (-b * y - r) / a
    hi = (-b * y + r) / a
    sl = wp.float64(0.01) + wp.float64(1.0e-6) * (wp.abs(lo) + wp.abs(hi))
    m = wp.float64(mu_x)
    i0 = wp.max(int(wp.ceil(m + lo - wp.float64(0.5) - sl)), c0)
    i1 = wp.min(int(wp.floor(m + hi - wp.float64(0.5) + sl)) + 1, c1)
    return wp.vec2i(i0, wp.max(i1, i0))
'''


def _sub(text: str, old: str, new: str, count: int = 1) -> str:
    assert text.count(old) == count, f"raster_variants: the patched text moved ({old[:60]!r})"
    return text.replace(old, new)


def _span(t: str, min_cols: int) -> str:
    t = _sub(t, "\n\n@wp.func\ndef _tile_rect(", SPAN_FUNCS + "\n\n@wp.func\ndef _tile_rect(")
    t = _sub(t, '''        cmask = _bits(cols[0] - x0, cols[1] - x0)
        for py in range(rows[0], rows[1]):
            ri = row0 + py - y0
            live = cmask - (row_done[ri] & cmask)  # box pixels of this row that have not stopped
            if live == 0:
                continue
            dy = float(py) + 0.5 - mu[1]
            for px in range(cols[0], cols[1]):''', f'''        cmask = _bits(cols[0] - x0, cols[1] - x0)
        span = cols[1] - cols[0] >= {min_cols}
        thr2 = wp.float64(0.0)
        if span:
            thr2 = _span_thr(q, thr)
        for py in range(rows[0], rows[1]):
            ri = row0 + py - y0
            live = cmask - (row_done[ri] & cmask)
            if live == 0:
                continue
            dy = float(py) + 0.5 - mu[1]
            rc = cols
            if span:
                rc = _row_cols(mu[0], dy, q, thr2, cols[0], cols[1])
                live = live & _bits(rc[0] - x0, rc[1] - x0)
                if live == 0:
                    continue
            for px in range(rc[0], rc[1]):''')
    return _sub(t, '''        cols = _axis_range_e(mu[0], rv[7], x0, x1)
        for py in range(rows[0], rows[1]):
            if k >= row_last[row0 + py - y0]:  # every pixel of the row stopped before k
                continue
            dy = float(py) + 0.5 - mu[1]
            for px in range(cols[0], cols[1]):''', f'''        cols = _axis_range_e(mu[0], rv[7], x0, x1)
        span = cols[1] - cols[0] >= {min_cols}
        thr2 = wp.float64(0.0)
        if span:
            thr2 = _span_thr(q, thr)
        for py in range(rows[0], rows[1]):
            if k >= row_last[row0 + py - y0]:
                continue
            dy = float(py) + 0.5 - mu[1]
            rc = cols
            if span:
                rc = _row_cols(mu[0], dy, q, thr2, cols[0], cols[1])
            for px in range(rc[0], rc[1]):''')


def _branchless(t: str) -> str:
    t = _sub(t, '''                if extras != 0:
                    out_normal[p] += w * wp.vec3(rv[13], rv[14], rv[15])
                    if out_median[p] == 0.0 and next_T <= 0.5:
                        out_median[p] = zg
                    if w > best_w[p]:
                        best_w[p] = w
                        out_part[p] = part[g]''', '''                if extras != 0:
                    out_normal[p] += w * nrm
                    med = out_median[p]
                    out_median[p] = wp.where(med == 0.0 and next_T <= 0.5, zg, med)
                    bw = best_w[p]
                    out_part[p] = wp.where(w > bw, pg, out_part[p])
                    best_w[p] = wp.max(w, bw)''')
    return _sub(t, '''        zg = rv[12]
        cmask = _bits(cols[0] - x0, cols[1] - x0)''', '''        zg = rv[12]
        nrm = wp.vec3(rv[13], rv[14], rv[15])
        pg = int(0)
        if extras != 0:
            pg = part[g]
        cmask = _bits(cols[0] - x0, cols[1] - x0)''')


def _texp(t: str) -> str:
    vals = ", ".join(repr(float(math.exp(-i / 8.0))) for i in range(48))
    funcs = f'''

vec48 = wp.types.vector(length=48, dtype=wp.float32)
EXP_TAB = wp.constant(vec48({vals}))


@wp.func
def _texp(x: float) -> float:
    i = wp.min(int(-8.0 * x), 47)
    r = x + float(i) * 0.125
    e = 1.0 + r * (1.0 + r * (0.5 + r * (0.16666667 + r * (0.041666668 + r * 0.008333334))))
    return EXP_TAB[i] * e
'''
    t = _sub(t, "\n\n@wp.func\ndef _pair_maha(", funcs + "\n\n@wp.func\ndef _pair_maha(")
    return _sub(t, "wp.exp(-0.5 * maha)", "_texp(-0.5 * maha)", 2)


def _noexp(t: str) -> str:
    return _sub(t, "alpha = wp.min(ALPHA_MAX, o * wp.exp(-0.5 * maha))", "alpha = wp.min(ALPHA_MAX, o * (1.0 - 0.09 * maha))")


def _loop(t: str) -> str:
    return _sub(t, '''                if maha > thr:  # outside the cut-off ellipse (with its margin): α < 1/255
                    continue
                p = py * width + px''', '''                if maha > thr:  # outside the cut-off ellipse (with its margin): α < 1/255
                    continue
                if extras != 7:
                    continue
                p = py * width + px''')


def variant_text(name: str, today: str) -> str:
    if name.startswith("span"):
        return _span(today, int(name[4:]))
    return {"branchless": _branchless, "texp": _texp, "noexp": _noexp, "loop": _loop}[name](today)


def load(name: str, kernels_text: str, tmp: Path):
    """``autograd`` of a temporary copy of nodes/render whose kernels.py is ``kernels_text``."""
    pkg = tmp / f"rv_{name}"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for f in FILES:
        text = kernels_text if f == "kernels.py" else (ROOT / "nodes/render" / f).read_text()
        (pkg / f).write_text(text.replace("from .. import _native", "from splatbridge.nodes import _native"))
    return importlib.import_module(f"{pkg.name}.autograd")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("variants", nargs="+")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=11)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--fwd-only", action="store_true", help="forward only (parameters without gradients)")
    ap.add_argument("--no-extras", action="store_true", help="extra_outputs=False (the fit's setting)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="raster_variants_"))
    sys.path.insert(0, str(tmp))
    today = (ROOT / "nodes/render/kernels.py").read_text()
    mods = {"today": load("today", today, tmp)}
    for v in a.variants:
        mods[v] = load(v, variant_text(v, today), tmp)
    for m in mods.values():
        m.set_threads(a.threads)
    s, w2c, Kt = RB.scene(a.n, a.res)
    cot = RB.cotangents(a.res)
    extras = not a.no_extras

    def once(m, grad=True):
        params = [s[k].clone().requires_grad_(grad) for k in RB.ARGS]
        c0 = time.process_time()
        out = m.rasterize(*params, w2c, Kt, a.res, a.res, extra_outputs=extras)
        c1 = time.process_time()
        if grad:
            RB.backward(out, cot)
        return c1 - c0, time.process_time() - c1, [p.grad for p in params], out

    _, _, g0, o0 = once(mods["today"])
    for k, m in list(mods.items())[1:]:
        _, _, g, o = once(m)
        same = all(torch.equal(x, y) for x, y in zip(g, g0)) and all(torch.equal(o[x], o0[x]) for x in ("rgb", "alpha", "depth"))
        d = float((o["rgb"] - o0["rgb"]).detach().abs().max())
        print(f"{k}: same bytes as today: {same} (max |Δrgb| {d:.2e})")
    times = {k: ([], []) for k in mods}
    for i in range(a.reps):
        for k in (list(mods) if i % 2 == 0 else list(mods)[::-1]):
            f, b, _, _ = once(mods[k], grad=not a.fwd_only)
            times[k][0].append(f)
            times[k][1].append(b)
    print(f"{a.n} Gaussians / {a.res}², {a.threads} thread(s), extras {extras}, {a.reps} interleaved reps, "
          f"load {os.getloadavg()[0]:.1f}")
    t_f, t_b = (statistics.median(x) for x in times["today"])
    for k, (f, b) in times.items():
        line = f"{k:11s} fwd CPU median {statistics.median(f) * 1e3:6.1f} ms (min {min(f) * 1e3:6.1f}), today/this {t_f / statistics.median(f):.3f}"
        if not a.fwd_only:
            line += f" | bwd CPU median {statistics.median(b) * 1e3:6.1f} ms (min {min(b) * 1e3:6.1f}), today/this {t_b / statistics.median(b):.3f}"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
