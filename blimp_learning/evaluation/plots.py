"""The learning-curve figure of the demo, ``blimp eval`` and the online experiment.

One panel per output, the caller drawing its lines in each; matplotlib is imported when a
figure is drawn, so that importing a module that can plot does not need it.
"""
from pathlib import Path
from typing import Callable, Sequence

#: The heave model's outputs, as the panels' y labels name them.
HEAVE_OUTPUTS = ('height $h$ [m]', r'speed $\dot{h}$ [m/s]')


def learning_curve(path: Path, draw: Callable, x_label: str, y_labels: Sequence[str], title: str,
                   legend: str = 'first', figsize=(9, 3.6)) -> Path:
    """Write a figure of one panel per output to ``path``; ``draw(ax, j)`` draws output j's lines.

    legend: 'first' (on the first panel), 'each' (on every panel) or 'none'.
    """
    import matplotlib
    matplotlib.use('Agg')   # files only; no display on the robot or in CI
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(y_labels), figsize=figsize)
    for j, (ax, label) in enumerate(zip(axes, y_labels, strict=True)):
        draw(ax, j)
        ax.set_xlabel(x_label)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if legend == 'each':
            ax.legend(fontsize=7)
    if legend == 'first':
        axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
