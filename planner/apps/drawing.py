"""What the applications' pictures share: matplotlib (Agg, imported lazily), saving a
figure, and the per-UAV colours and legends."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

LAYER_COLOUR_MAPS = ("Blues", "Oranges", "Greens", "Purples", "Reds")
"""Colour map of layer q (cycled): its UAVs are shades of one colour."""


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg back end (files, no screen), imported on first use."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: Path, *, dpi: int, rect: tuple[float, ...] | None = None) -> Path:
    """Lay ``fig`` out (``tight_layout`` within ``rect``), write it to ``path``, close it."""
    fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def uav_shades(
    layer_of: Mapping[int, int], layer_sizes: Sequence[int], ids: Sequence[int]
) -> dict[int, Any]:
    """An RGBA colour per UAV id: layer q's map of :data:`LAYER_COLOUR_MAPS`, its k-th UAV
    (in the order of ``ids``) at 0.45 + 0.5 k / (size_q − 1) along the map."""
    plt = pyplot()
    cmaps = [plt.get_cmap(c) for c in LAYER_COLOUR_MAPS]
    styles = {}
    count: dict[int, int] = {}
    for uid in ids:
        q = layer_of[uid]
        k = count.get(q, 0)
        count[q] = k + 1
        styles[uid] = cmaps[q % len(cmaps)](0.45 + 0.5 * k / max(1, layer_sizes[q] - 1))
    return styles


def uav_legend(owner: Any, ax: Any, uavs: int, *, most: int, **options: Any) -> bool:
    """The legend of the per-UAV lines of ``ax``, on ``owner`` (``ax`` or its figure).

    Drawn only for ``uavs`` ≤ ``most`` (a longer legend hides the curves); ``options`` go
    to ``owner.legend``. Returns whether it was drawn.
    """
    if uavs > most:
        return False
    owner.legend(*ax.get_legend_handles_labels(), **options)
    return True
