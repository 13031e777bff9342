"""The room figure: the box, the viable set of a model, and the states and targets of one flight.

Drawn by ``bench/bench_envelope.py --figure`` for docs/architecture.md §3. matplotlib is imported
when the figure is drawn.
"""
from pathlib import Path
from typing import Callable

import numpy as np

from blimp_learning.online.viable import viable


def viable_grid(predict: Callable, a: float, lo, hi, dt: float, n: int = 121):
    """(h (n,), ḣ (n,), mask (n, n) [ḣ, h]) of the states viable with action a by ``predict``."""
    h, v = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
    H, V = np.meshgrid(h, v)
    X = np.column_stack([H.ravel(), V.ravel(), np.full(H.size, a)])
    return h, v, viable(predict, X, float(lo[0]), float(hi[0]), dt).reshape(H.shape)


def room_figure(path: Path, predict: Callable, lo, hi, dt: float, states: np.ndarray, targets: np.ndarray,
                walls=(-1.1, 1.1), title: str = '') -> Path:
    """Write the figure: the viable set at a = 0 (filled) and a = ±1 (lines), the flown (h, ḣ), the targets.

    states (N, 2) [h, ḣ]; targets (K, 3) [h*, ḣ*, a*]; lo, hi: the box's [h, ḣ, a] corners.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    h, v, mask = viable_grid(predict, 0.0, lo, hi, dt)
    ax.contourf(v, h, mask.T.astype(float), levels=[0.5, 1.5], colors=['#d9ead3'])
    for a, style in ((1.0, '--'), (-1.0, ':')):
        ax.contour(v, h, viable_grid(predict, a, lo, hi, dt)[2].T.astype(float), levels=[0.5],
                   colors='#38761d', linestyles=style, linewidths=1)
    ax.plot(states[:, 1], states[:, 0], color='0.55', lw=0.4, alpha=0.7, label=r'flown $(h, \dot{h})$')
    sc = ax.scatter(targets[:, 1], targets[:, 0], c=targets[:, 2], cmap='coolwarm', vmin=-1, vmax=1,
                    s=22, edgecolors='k', linewidths=0.4, zorder=3, label='targets asked')
    ax.add_patch(plt.Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], fill=False, lw=1.2))
    for w in walls:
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
