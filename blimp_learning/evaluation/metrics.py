"""How far predictions are from the truth: the one RMSE the experiments, demo and eval report."""
import numpy as np


def rms_error(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-output root mean squared error of predicted (N, n) against truth (N, n): (n,).

    An empty set (N = 0) gives NaN for every output.
    """
    truth = np.asarray(truth, dtype=float)
    if len(truth) == 0:
        return np.full(truth.shape[1], np.nan)
    return np.sqrt(np.mean((np.asarray(predicted, dtype=float) - truth) ** 2, axis=0))
