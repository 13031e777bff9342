"""The room figure: the box, the viable set of a model, and the states and targets of one flight.

Drawn by ``bench/bench_envelope.py --figure`` for docs/architecture.md §3. matplotlib is imported
when the figure is drawn.
"""
from pathlib import Path

import numpy as np

from blimp_learning.evaluation.model_map import grid_states, viable_grid

FIGURE_GRID = 121   # cells per side of the viable sets drawn


def room_figure(path: Path, learner, states: np.ndarray, targets: np.ndarray, walls, title: str = '') -> Path:
    """Write the figure: the viable set at a = 0 (filled) and a = ±1 (lines), the flown (h, ḣ), the targets.

    ``learner``: the OnlineLearner whose model judges viability (``model_map.viable_grid``) and
    whose box is drawn; states (N, 2) [h, ḣ]; targets (K, 3) [h*, ḣ*, a*]; walls: (floor, ceiling).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    lo, hi, n = learner.lo, learner.hi, FIGURE_GRID
    cells = grid_states(lo, hi, n)
    h, v = cells[::n, 0][::-1], cells[:n, 1]   # the lattice's rows run h from the top: flipped to ascending

    def mask(a: float) -> np.ndarray:
        return viable_grid(learner, [a], n)[::-1].astype(float)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.contourf(v, h, mask(0.0), levels=[0.5, 1.5], colors=['#d9ead3'])
    for a, style in ((1.0, '--'), (-1.0, ':')):
        ax.contour(v, h, mask(a), levels=[0.5], colors='#38761d', linestyles=style, linewidths=1)
    ax.plot(states[:, 1], states[:, 0], color='0.55', lw=0.4, alpha=0.7, label=r'flown $(h, \dot{h})$')
    sc = ax.scatter(targets[:, 1], targets[:, 0], c=targets[:, 2], cmap='coolwarm', vmin=-1, vmax=1,
                    s=22, edgecolors='k', linewidths=0.4, zorder=3, label='targets asked')
    ax.add_patch(plt.Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], fill=False, lw=1.2))
    for w in walls:
        if np.isfinite(w):   # the paper preset has none
            ax.axhline(w, color='#990000', lw=1.5)
    ax.plot([], [], color='#38761d', ls='--', lw=1, label='viable at a = +1')
    ax.plot([], [], color='#38761d', ls=':', lw=1, label='viable at a = −1')
    ax.fill([], [], color='#d9ead3', label='viable at a = 0')
    fig.colorbar(sc, ax=ax, label='target a*')
    ax.set_xlabel(r'speed $\dot{h}$ [m/s]')
    ax.set_ylabel('height h [m] (walls in red, box in black)')
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc='lower left')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
