"""Input checks shared by the GP models: each failure is a ValueError naming the problem."""
import numpy as np


def check_inputs(X, D: int = None, name: str = 'X') -> np.ndarray:
    """X as a finite float (N, D) array with N ≥ 1 (and D columns when D is given)."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ValueError(f'Expected 2D array {name} of shape (N, D), got {X.ndim}D array of shape {X.shape}')
    if X.shape[0] == 0:
        raise ValueError(f'{name} is empty: shape {X.shape}')
    if D is not None and X.shape[1] != D:
        raise ValueError(f'{name} must have {D} columns (the model was fit with D={D}), got {X.shape[1]}')
    if X.shape[1] == 0:
        raise ValueError(f'{name} has no columns: shape {X.shape}')
    if not np.all(np.isfinite(X)):
        raise ValueError(f'{name} has non-finite values (NaN or inf) in rows '
                         f'{np.flatnonzero(~np.all(np.isfinite(X), axis=1))[:5].tolist()}')
    return X


def check_outputs(Y, N: int, m: int, name: str = 'Y') -> np.ndarray:
    """Y as a float (N, m) array; NaN marks an unobserved output, ±inf is an error."""
    Y = np.asarray(Y, dtype=float)
    if m == 1 and Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2 or Y.shape != (N, m):
        raise ValueError(f'{name} must have shape (N, n_outputs) = ({N}, {m}), got {Y.shape}')
    if np.any(np.isinf(Y)):
        raise ValueError(f'{name} has infinite values (use NaN for an unobserved output)')
    return Y


def constant_columns(X: np.ndarray) -> np.ndarray:
    """Indices of the columns of X (N, D) that do not vary: a GP can neither scale nor learn their length."""
    return np.flatnonzero(np.ptp(X, axis=0) == 0)


def check_training_data(X, Y, m: int, min_rows: int = 2):
    """Validated (X (N, D), Y (N, m)) for fitting: enough rows, varying inputs, observed outputs."""
    X = check_inputs(X)
    Y = check_outputs(Y, X.shape[0], m)
    if X.shape[0] < min_rows:
        raise ValueError(f'X has {X.shape[0]} row(s); at least {min_rows} are needed to fit')
    const = constant_columns(X)
    if const.size:
        raise ValueError(f'X has constant input column(s) {const.tolist()}: their length scales '
                         'cannot be learned and standardisation would divide by zero')
    counts = np.sum(np.isfinite(Y), axis=0)
    for i, c in enumerate(counts):
        if c == 0:
            raise ValueError(f'Y[:, {i}] is all NaN: output {i} is never observed')
        if c < min_rows:
            raise ValueError(f'Y[:, {i}] has {c} observed value(s); at least {min_rows} are needed')
    return X, Y


def non_finite_state(gp, nll: float) -> str:
    """What of a fitted GP's state is non-finite ('' if nothing): the LML, params or weights."""
    if not np.isfinite(nll):
        return 'log marginal likelihood'
    for key, value in getattr(gp, 'params_', {}).items():
        if not np.all(np.isfinite(value)):
            return f'hyperparameter {key}'
    if not np.all(np.isfinite(getattr(gp, 'alpha_', 0.0))):
        return 'posterior weights'
    if gp.is_sparse and not np.all(np.isfinite(gp.sparse_.weights)):
        return 'sparse posterior weights'
    return ''
