"""Compositing experiments for issue 19, measured in one process: the scalar per-pixel kernels of wave 5
(``nodes/render`` at SCALAR_COMMIT, read from git) against today's 8-pixel-run kernels and against variants of
the scalar ``kernels.py`` made by text substitution, each loaded as its own temporary package (own Warp
module), interleaved; CPU milliseconds (``time.process_time``) of the 100 k / 512² forward and backward, and
the compositing launches' own CPU (``threads.last_thread_cpu``).

    python benchmarks/support/raster_variants.py [--threads 1] [--reps 11] [--fwd-only] [--no-extras]
                                                 [--fit-scene] [--base COMMIT] [--profile] [VARIANT...]

``--base COMMIT``: the baseline is ``nodes/render`` at COMMIT (default SCALAR_COMMIT) and ``today`` the tree's
kernels.py with COMMIT's other modules (an A/B of uncommitted kernels, or of this wave against the last).
``--profile``: CPU ms per kernel as well (every launch timed by its thread's CPU clock; use 1 thread). The
tables give CPU ms of all threads, and the forward's and backward's wall ms.

``--fit-scene``: ``benchmarks/fit_step.py``'s scene (gearbox, 30 k seed Gaussians, 128², first view) in place
of the 100 k / 512² one.

Always measured: ``scalar`` (the baseline) and ``today`` (the tree). Variants of the scalar kernels (only
``span*``, ``branchless`` and ``o3`` keep every byte; each one's first render is compared with the scalar
one: outputs and gradients, ``torch.equal``, else the largest differences):

- ``spanN``: per-row conservative x-spans (float64 quadratic, cut widened by 1e-5·κ, 0.01 px + 1e-6
  relative slack) for Gaussian-tile boxes at least N px wide, forward and backward;
- ``branchless``: the extras (normal, median depth, part id) stored without data-dependent branches;
- ``texp``: exp by a 48-entry table of e^(-i/8) and a degree-5 polynomial (max |Δrgb| ~4e-7: changes bytes);
- ``noexp``: α = o·(1 − 0.09 d²) (wrong; an upper bound on what any exp could save, confounded by the
  earlier saturation it causes);
- ``loop``: every pair stops right after the Mahalanobis test (the loop and test alone; no early stop);
- ``o3``: the module compiled at ``optimization_level`` 3 (Warp's CPU default is 2; ``-march=native`` is
  already its default CPU flag).

Variants of today's kernels: ``lanesexp`` (Warp's expf per lane in place of ``_exp8``: the 8-pixel runs with
the scalar kernels' exact α, so its forward outputs must equal the scalar bytes, all six with extras; its
gradients differ in the last digits only by the summation order).

It lives in benchmarks/support/ so the benchmark smoke test does not take it for a benchmark. A variant
asserts when the text it patches has moved.
"""

from __future__ import annotations

import argparse
import collections
import importlib
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
import warp as wp

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import raster as RB  # noqa: E402

FILES = ("kernels.py", "autograd.py", "reference.py", "surfel_kernels.py", "buffers.py", "threads.py")
SCALAR_COMMIT = "884998e"  # the last scalar per-pixel compositing (wave 5)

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


def _o3(t: str) -> str:
    return _sub(t, "_native.warp()\n", "_native.warp()\nwp.set_module_options({\"optimization_level\": 3})\n")


def _lanesexp(t: str) -> str:
    return _sub(t, "G = _exp8(x)\n", "G = _exp8_lanes(x)\n", 2)


TODAY_VARIANTS = {"lanesexp": _lanesexp}


def variant_text(name: str, scalar: str, today: str) -> str:
    if name in TODAY_VARIANTS:
        return TODAY_VARIANTS[name](today)
    if name.startswith("span"):
        return _span(scalar, int(name[4:]))
    return {"branchless": _branchless, "texp": _texp, "noexp": _noexp, "loop": _loop, "o3": _o3}[name](scalar)


def _git_text(commit: str, name: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:nodes/render/{name}"], check=True,
                          capture_output=True, text=True).stdout


def _files(commit: str | None) -> list[str]:
    """The modules of nodes/render at ``commit`` (None: the tree)."""
    if commit is None:
        return sorted(f.name for f in (ROOT / "nodes/render").glob("*.py"))
    out = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", commit, "nodes/render/"], check=True,
                         capture_output=True, text=True).stdout.split()
    return [Path(f).name for f in out if f.endswith(".py")]


def load(name: str, kernels_text: str, tmp: Path, commit: str | None):
    """``autograd`` of a temporary copy of nodes/render (at ``commit``, None: the tree) whose kernels.py is
    ``kernels_text``."""
    pkg = tmp / f"rv_{name}"
    pkg.mkdir()
    for f in _files(commit):
        text = kernels_text if f == "kernels.py" else (
            (ROOT / "nodes/render" / f).read_text() if commit is None else _git_text(commit, f))
        (pkg / f).write_text(text.replace("from .. import _native", "from splatbridge.nodes import _native"))
    (pkg / "__init__.py").write_text("")
    return importlib.import_module(f"{pkg.name}.autograd")


def _thread_cpu(m, name: str) -> float:
    """CPU seconds of ``m``'s last compositing launches (summed over its workers)."""
    return sum(sys.modules[m.__name__.rsplit(".", 1)[0] + ".threads"].last_thread_cpu[name])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("variants", nargs="*")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=11)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--fwd-only", action="store_true", help="forward only (parameters without gradients)")
    ap.add_argument("--no-extras", action="store_true", help="extra_outputs=False (the fit's setting)")
    ap.add_argument("--fit-scene", action="store_true", help="benchmarks/fit_step.py's scene (gearbox, 30 k, 128²)")
    ap.add_argument("--base", default=SCALAR_COMMIT,
                    help="the baseline's commit (all of nodes/render from it; default: the wave-5 scalar kernels); "
                         "e.g. HEAD for an A/B of the tree's uncommitted kernels.py against the last commit (then "
                         "'today' is the tree's kernels.py with the base commit's other modules)")
    ap.add_argument("--today", default=None,
                    help="with --base: 'today' is kernels.py at this commit instead of the tree's (A/B of two commits)")
    ap.add_argument("--profile", action="store_true",
                    help="also CPU ms per kernel (every launch timed by its thread's CPU clock; use --threads 1)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="raster_variants_"))
    sys.path.insert(0, str(tmp))
    scalar = _git_text(a.base, "kernels.py")
    today = (ROOT / "nodes/render/kernels.py").read_text() if a.today is None else _git_text(a.today, "kernels.py")
    mods = {"scalar": load("scalar", scalar, tmp, a.base), "today": load("today", today, tmp, None if a.base == SCALAR_COMMIT else a.base)}
    for v in a.variants:
        mods[v] = load(v, variant_text(v, scalar, today), tmp, None if v in TODAY_VARIANTS else SCALAR_COMMIT)
    for m in mods.values():
        m.set_threads(a.threads)
    if a.fit_scene:  # benchmarks/fit_step.py's gearbox scene (30 k seed Gaussians), its first view
        import fit
        from splatbridge.nodes.fit.model import SplatModel

        init, cams, _ = fit._step_scene(fit.STEP)
        import fit_step

        model = SplatModel(init, 0, fit_step.LRS, True)
        s = {k: model.params[k].detach().clone() for k in RB.ARGS[:4]}
        s["sh"] = model.sh.detach().clone()
        w2c = torch.tensor(cams.w2c[0], dtype=torch.float32)
        Kt = torch.tensor([cams.fx[0], cams.fy[0], cams.cx[0], cams.cy[0]], dtype=torch.float32)
        a.res, a.n = cams.width, len(s["means"])
    else:
        s, w2c, Kt = RB.scene(a.n, a.res)
    cot = RB.cotangents(a.res)
    extras = not a.no_extras

    def once(m, grad=True):
        params = [s[k].clone().requires_grad_(grad) for k in RB.ARGS]
        c0, w0 = time.process_time(), time.perf_counter()
        out = m.rasterize(*params, w2c, Kt, a.res, a.res, extra_outputs=extras)
        c1, w1 = time.process_time(), time.perf_counter()
        comp = _thread_cpu(m, "composite")
        comp_b = w_b = float("nan")
        if grad:
            RB.backward(out, cot)
            w_b = time.perf_counter() - w1
            comp_b = _thread_cpu(m, "composite_backward")
        return (c1 - c0, time.process_time() - c1, comp, comp_b, w1 - w0, w_b), [p.grad for p in params], out

    _, g0, o0 = once(mods["scalar"])
    o0 = {x: v.detach() for x, v in o0.items()}
    for k, m in list(mods.items())[1:]:
        _, g, o = once(m)
        o = {x: v.detach() for x, v in o.items()}
        keys = ("rgb", "alpha", "depth") + (("median_depth", "normal", "part_id") if extras else ())
        same_fwd = all(torch.equal(o[x], o0[x]) for x in keys)
        same = same_fwd and all(torch.equal(x, y) for x, y in zip(g, g0))
        fwd = max(float(((o[x] - o0[x]).abs() / o0[x].abs().clamp_min(1e-3)).max()) for x in ("rgb", "alpha"))
        grad = max(float((x - y).abs().max() / y.abs().max()) for x, y in zip(g, g0))
        print(f"{k}: same bytes as scalar: {same} (outputs {', '.join(keys)}: {same_fwd}); max |Δrgb| {float((o['rgb'] - o0['rgb']).abs().max()):.2e}, "
              f"max relative rgb/alpha difference (values >= 1e-3) {fwd:.2e}, max |Δgrad| / max |grad| {grad:.2e}")
    times = {k: ([], [], [], [], [], []) for k in mods}
    prof = {k: collections.defaultdict(list) for k in mods}
    launch, sort = wp.launch, wp.utils.radix_sort_pairs
    cur = {}

    def timed(name, fn):
        def run(*args, **kw):
            t = time.thread_time()
            try:
                return fn(*args, **kw)
            finally:
                cur[name] = cur.get(name, 0.0) + time.thread_time() - t
        return run

    if a.profile:
        wp.launch = lambda kernel, *args, **kw: timed(
            kernel.key.split("__")[0] + (" (adjoint)" if kw.get("adjoint") else ""), launch)(kernel, *args, **kw)
        wp.utils.radix_sort_pairs = timed("radix sorts", sort)
    try:
        for i in range(a.reps):
            for k in (list(mods) if i % 2 == 0 else list(mods)[::-1]):
                cur.clear()
                for lst, v in zip(times[k], once(mods[k], grad=not a.fwd_only)[0]):
                    lst.append(v)
                for name, v in cur.items():
                    prof[k][name].append(v)
    finally:
        wp.launch, wp.utils.radix_sort_pairs = launch, sort
    print(f"{a.n} Gaussians / {a.res}², {a.threads} thread(s), extras {extras}, {a.reps} interleaved reps, "
          f"load {os.getloadavg()[0]:.1f}; CPU ms (all threads; the last two columns wall ms), median (base / this)")
    med = {k: [statistics.median(x) * 1e3 for x in v] for k, v in times.items()}
    cols = ("fwd", "bwd", "composite", "composite_backward", "fwd wall", "bwd wall")
    sel = (0, 2, 4) if a.fwd_only else range(6)
    print("| kernels | " + " | ".join(cols[j] for j in sel) + " |")
    print("|---" * (len(sel) + 1) + "|")
    for k, v in med.items():
        cells = [f"{v[j]:.1f} ({med['scalar'][j] / v[j]:.2f}×)" for j in sel]
        print(f"| {k} | " + " | ".join(cells) + " |")
    if a.profile:
        names = sorted(prof["today"], key=lambda x: -statistics.median(prof["today"][x]))
        print("\nCPU ms per kernel, median (per-launch thread CPU; sum over workers)\n")
        print("| kernel | " + " | ".join(mods) + " |")
        print("|---" * (len(mods) + 1) + "|")
        for name in names:
            print(f"| {name} | " + " | ".join(
                f"{statistics.median(prof[k][name]) * 1e3:.2f}" if prof[k].get(name) else "—" for k in mods) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
