"""gsplat on the CPU: ``rasterization`` with gsplat 1.5's signature, return and meta, on the Warp rasteriser.

Swap ``from gsplat import rasterization`` for ``from splatbridge.gsplat import rasterization``; gsplat's
strategies (``gsplat.strategy.DefaultStrategy``) work on the returned meta. See docs/gsplat_on_cpu.md.
"""

from .rendering import rasterization

__all__ = ["rasterization"]
