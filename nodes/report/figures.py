"""Report figures (matplotlib, Agg): render grids (GT | prediction | error heatmap | parts) and plots, as PNG bytes."""

from __future__ import annotations

import io

import numpy as np

from splatbridge.artifacts import RenderSet
from splatbridge.artifacts.metrics import psnr_from_mse



HELD_OUT_COLOUR = "#d62728"  # held-out (test) views in every per-view chart, table and grid
TRAIN_COLOUR = "#4c78a8"


def part_palette(n: int) -> np.ndarray:
    """(n, 3) float RGB in [0, 1], the same colours for the same part ids in every figure."""
    import matplotlib

    base = np.concatenate([matplotlib.colormaps["tab10"].colors, matplotlib.colormaps["tab20b"].colors])[:, :3]
    reps = int(np.ceil(max(n, 1) / len(base)))
    return np.tile(base, (reps, 1))[:max(n, 1)]


def colour_parts(part_id: np.ndarray, n_parts: int | None = None) -> np.ndarray:
    """(H, W) int part ids (-1 background) -> (H, W, 3) float RGB."""
    n = int(part_id.max()) + 1 if n_parts is None else n_parts
    pal = part_palette(max(n, 1))
    out = np.zeros(part_id.shape + (3,))
    fg = part_id >= 0
    out[fg] = pal[np.clip(part_id[fg], 0, len(pal) - 1)]
    return out


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _views(n: int, max_views: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, max_views)).round().astype(int))


def psnr_per_view(gt: RenderSet, pred: RenderSet) -> np.ndarray:
    """(C,) PSNR in dB of pred vs gt RGB (peak 1), over the whole image; inf for an exact view."""
    mse = ((gt.rgb.astype(np.float64) - pred.rgb.astype(np.float64)) ** 2).mean(axis=(1, 2, 3))
    return psnr_from_mse(mse)


def render_grid(gt: RenderSet | None, pred: RenderSet | None, *, max_views: int = 6,
                held_out: np.ndarray | None = None) -> tuple[bytes, list[str], float]:
    """PNG of rows = views, columns = GT | prediction | |error| heatmap | parts; returns (png, column names, error max).
    ``held_out`` (C,) bool marks held-out views in the row labels (red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = gt if gt is not None else pred
    views = _views(len(ref), max_views)
    cols, err_max = [], 0.0
    if gt is not None:
        cols.append("ground truth")
    if pred is not None:
        cols.append("prediction")
    both = gt is not None and pred is not None
    if both:
        cols.append("|error| heatmap")
        err = np.abs(gt.rgb[views].astype(np.float64) - pred.rgb[views].astype(np.float64)).mean(-1)
        err_max = float(max(err.max(), 1e-6))
    parts_src = pred if pred is not None and pred.part_id is not None else (gt if gt is not None and gt.part_id is not None else None)
    if parts_src is not None:
        cols.append("parts")
        n_parts = int(max(parts_src.part_id.max() + 1, len(parts_src.part_names or [])))
    fig, axes = plt.subplots(len(views), len(cols), figsize=(2.6 * len(cols), 2.6 * len(views)), squeeze=False)
    for r, v in enumerate(views):
        c = 0
        for rs in (gt, pred):
            if rs is not None:
                axes[r, c].imshow(np.clip(rs.rgb[v], 0, 1))
                c += 1
        if both:
            im = axes[r, c].imshow(err[r], cmap="inferno", vmin=0.0, vmax=err_max)
            fig.colorbar(im, ax=axes[r, c], fraction=0.046, pad=0.02)
            c += 1
        if parts_src is not None:
            axes[r, c].imshow(colour_parts(parts_src.part_id[v], n_parts))
        for a in axes[r]:
            a.set_xticks([])
            a.set_yticks([])
        held = held_out is not None and v < len(held_out) and bool(held_out[v])
        axes[r, 0].set_ylabel(f"view {v}" + (" (held-out)" if held else ""), color=HELD_OUT_COLOUR if held else "black")
    for c, name in enumerate(cols):
        axes[0, c].set_title(name)
    return _png(fig), cols, err_max


def bar_plot(labels: list[str], values: list[float], *, ylabel: str, title: str, ref_line: float | None = None,
             colors: list[str] | None = None, legend: dict[str, str] | None = None) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(4.0, 0.5 * len(labels) + 2), 3.0))
    # a non-finite value (PSNR of an exact match is inf) gets no bar; the caller's table states it
    ax.bar(range(len(values)), [v if np.isfinite(v) else np.nan for v in values], color=colors or "#4c78a8")
    ax.set_xticks(range(len(values)))
    ax.set_xticklabels(labels, rotation=30, ha="right")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if ref_line is not None:
        ax.axhline(ref_line, color="#d62728", ls="--", lw=1)
    if legend:
        from matplotlib.patches import Patch

        ax.legend(handles=[Patch(color=c, label=k) for k, c in legend.items()], loc="lower right", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return _png(fig)
