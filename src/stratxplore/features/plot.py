"""Pictures of observations (matplotlib, PNG)."""

import os

import numpy as np

from .bev import BEVBuilder


def draw_bev(builder: BEVBuilder, node: int, heading: float, out: str | os.PathLike) -> None:
    """The ego-centric grid at ``node`` facing ``heading``: objects per cell (shade, with the most common name),
    navigable neighbours (green), the agent (red arrow, facing up)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..data.io import atomic_write

    bev = builder.build(node, heading)
    s, cell = builder.config.size, builder.config.cell
    extent = (-(s / 2) * cell, (s / 2) * cell, -(s / 2) * cell, (s / 2) * cell)
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(bev.counts, cmap="Greys", extent=extent, vmin=0, vmax=max(3, bev.counts.max()))
    names = _cell_names(builder, node, heading)
    half = s // 2
    for (row, col), name in names.items():
        ax.text((col - half) * cell, (half - row) * cell, name[:10], ha="center", va="center", fontsize=5,
                color="tab:blue")
    rows, cols = np.nonzero(bev.navigable)
    ax.scatter((cols - half) * cell, (half - rows) * cell, s=120, facecolors="none", edgecolors="tab:green",
               linewidths=2, label="navigable neighbour")
    ax.arrow(0, -0.3, 0, 0.5, width=0.08, color="tab:red", length_includes_head=True, label="agent")
    ax.set_xticks(np.arange(-half, half + 1) * cell, minor=True)
    ax.set_yticks(np.arange(-half, half + 1) * cell, minor=True)
    ax.grid(which="minor", color="0.85", linewidth=0.3)
    ax.set_xlabel("right (m)")
    ax.set_ylabel("forward (m)")
    graph = builder.graph
    ax.set_title(f"{graph.scan} {graph.ids[node][:8]}  heading {np.degrees(heading):.0f} deg\n"
                 f"{int(bev.counts.sum())} objects in view of the map")
    ax.legend(loc="lower right", fontsize=7)
    atomic_write(out, lambda f: fig.savefig(f, format="png", dpi=150, bbox_inches="tight"), binary=True)
    plt.close(fig)


def _cell_names(builder: BEVBuilder, node: int, heading: float) -> dict[tuple[int, int], str]:
    from collections import Counter

    s = builder.config.size
    floor = builder.graph.positions[node, 2] - builder.graph.heights[node]
    rel_z = builder.objects.positions[:, 2] - floor
    cells = builder.cells(node, heading, builder.objects.positions)
    keep = (cells >= 0) & (rel_z >= builder.config.floor_band[0]) & (rel_z <= builder.config.floor_band[1])
    by_cell: dict[int, Counter] = {}
    for c, name in zip(cells[keep], np.array(builder.objects.names, dtype=object)[keep]):
        by_cell.setdefault(int(c), Counter())[name] += 1
    return {divmod(c, s): counter.most_common(1)[0][0] for c, counter in by_cell.items()}
