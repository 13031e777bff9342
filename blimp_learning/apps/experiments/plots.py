"""Figures of the offline experiments: learning curves (Fig. 2d–f, Fig. 3) and picked points (Fig. 2a–c)."""
from typing import Dict, List, Sequence

import matplotlib

matplotlib.use('Agg')   # files only; no display on the robot or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .report import curves, mean_curve  # noqa: E402


def plot_rmse(rows: List[dict], path, tests: Sequence[str], outputs: Sequence[str], units: Sequence[str],
              methods: Sequence, title: str = '', errorbars: bool = True, x_from: int = 0) -> None:
    """Mean RMSE (± std with errorbars) over seeds vs training points: a row per test set, a panel per output.

    Points from x_from on; many rows read better as mean lines without bars (Δ rows dashed).
    """
    fig, axes = plt.subplots(len(tests), len(outputs), figsize=(4.8 * len(outputs), 3.6 * len(tests)),
                             squeeze=False)
    for r, t in enumerate(tests):
        for c, (o, u) in enumerate(zip(outputs, units, strict=True)):
            ax = axes[r, c]
            cv = curves(rows, f'rmse_{t}_{o}')
            for j, m in enumerate(methods):
                if m.name not in cv:
                    continue
                ns, mean, std = mean_curve(cv[m.name])
                keep = ns >= x_from
                ns, mean, std = ns[keep], mean[keep], std[keep]
                style = '--' if m.label.startswith('Δ') else '-'
                if errorbars:
                    ax.errorbar(ns + 0.15 * (j - len(methods) / 2), mean, yerr=std, capsize=2, lw=1.2,
                                marker='.', ms=4, label=m.label or m.name)
                else:
                    ax.plot(ns, mean, style, lw=1.3, label=m.label or m.name)
            ax.set_yscale('log')
            ax.set_title(f'{o} ({t})', fontsize=10)
            ax.set_xlabel('number of training points')
            ax.set_ylabel(f'RMSE [{u}]')
            ax.grid(alpha=0.3, which='both')
    axes[0, 0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def plot_points(kept: Dict[str, np.ndarray], n_init: int, path, names: Sequence[str], dims: Sequence[int],
                methods: Sequence, title: str = '') -> None:
    """Training points of one seed in 3 state-action dimensions: initial (squares), picked (asterisks)."""
    shown = [m for m in methods if m.name in kept]
    cols = min(3, len(shown))
    rows = int(np.ceil(len(shown) / cols))
    fig = plt.figure(figsize=(4.3 * cols, 4.0 * rows))
    for k, m in enumerate(shown):
        X = kept[m.name][:, list(dims)]
        ax = fig.add_subplot(rows, cols, k + 1, projection='3d')
        ax.scatter(*X[n_init:].T, marker='*', s=30, c='tab:blue', label='selected')
        ax.scatter(*X[:n_init].T, marker='s', s=40, c='tab:red', label='initial')
        ax.set_xlabel(names[dims[0]])
        ax.set_ylabel(names[dims[1]])
        ax.set_zlabel(names[dims[2]])
        ax.set_title(f'{m.label or m.name} ({len(X)} points)', fontsize=9)
    fig.axes[0].legend(fontsize=7, loc='upper left')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def plot_rule_ratios(cells: List[dict], path, systems: Sequence[str]) -> None:
    """Each rule's RMSE ratio to random (median over seeds) vs training points: a panel per system.

    cells: rows of ``rules.compare`` (system, n_points, output, rule, ratio); a line per rule and
    output, outputs told apart by marker.
    """
    fig, axes = plt.subplots(1, len(systems), figsize=(4.8 * len(systems), 3.8), squeeze=False)
    rules = sorted({c['rule'] for c in cells})
    markers = 'osD^v<>'
    for ax, s in zip(axes[0], systems, strict=True):
        outputs = list(dict.fromkeys(c['output'] for c in cells if c['system'] == s))
        for j, rule in enumerate(rules):
            for k, o in enumerate(outputs):
                pts = sorted((c['n_points'], c['ratio']) for c in cells
                             if (c['system'], c['rule'], c['output']) == (s, rule, o))
                if pts:
                    ax.plot(*zip(*pts, strict=True), marker=markers[k % len(markers)], ms=4, lw=1,
                            color=f'C{j}', label=rule if k == 0 else None)
        ax.axhline(1.0, color='k', lw=0.8)
        ax.set_yscale('log')
        ax.set_title(f'{s} (markers: {", ".join(outputs)})', fontsize=9)
        ax.set_xlabel('number of training points')
        ax.set_ylabel('RMSE / random (median over seeds)')
        ax.grid(alpha=0.3, which='both')
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
