"""MOGP model files: settings, data, standardisation, params and any sparse posterior in one .npz.

Pickle-free (np.load with allow_pickle=False) and tagged with FILE_FORMAT, so a foreign or
damaged file is a ValueError, never code run. The exact posterior is refactorised on load
from the stored pairs; the sparse one's statistics are stored as they are.
"""
import zipfile

import numpy as np
from scipy.linalg import LinAlgError

from .kernel import PARAM_KEYS, check_params
from .sparse import SparsePosterior

FILE_FORMAT = 'blimp_learning.gp.MOGP/1'
TRANSFORM = ('X_', 'Y_', 'x_mean_', 'x_scale_', 'y_mean_', 'y_scale_', 'noise_floor_', '_unit_x',
             '_unit_y')
PAIRS = ('Xt_', 't_', 'yt_')


def save(model, path) -> None:
    """Write a fitted MOGP to ``path``."""
    arrays = {'format': np.array(FILE_FORMAT),
              'settings': np.array([model.n_outputs, model.normalize, model.coupled, model.restarts,
                                    model.seed, model.max_iter], dtype=np.int64),
              'noise_floor': np.array([] if model.noise_floor is None else
                                      np.broadcast_to(model.noise_floor, (model.n_outputs,)), float),
              'length_floor': np.array([] if model.length_floor is None else
                                       np.broadcast_to(model.length_floor, (model.n_inputs,)), float),
              'length_ceiling': np.array([] if model.length_ceiling is None else
                                         np.broadcast_to(model.length_ceiling, (model.n_inputs,)), float),
              'amplitude_floor': np.array([] if model.amplitude_floor is None else [model.amplitude_floor]),
              'jitter': np.array(model.jitter_), 'last_fit_ok': np.array(model.last_fit_ok_)}
    for k in TRANSFORM + PAIRS + ('length_floor_',):
        arrays['state' + k] = getattr(model, k)
    for k in PARAM_KEYS:
        arrays['param_' + k] = model.params_[k]
    if model.is_sparse:
        sp = model.sparse_
        arrays.update(sparse_Z=sp.Z, sparse_S=sp.S, sparse_r=sp.r, sparse_n=np.array(sp.n_obs))
    with open(path, 'wb') as f:
        np.savez(f, **arrays)


def load(cls, path):
    """The ``cls`` (MOGP) model written by :func:`save`; ValueError for a corrupt or foreign file."""
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f'{path} is not a readable MOGP file: {e}') from e
    if not isinstance(data, dict) or str(data.get('format', '')) != FILE_FORMAT:
        raise ValueError(f'{path} is not a MOGP file (expected format {FILE_FORMAT!r})')
    try:
        n_out, normalize, coupled, restarts, seed, max_iter = (int(s) for s in data['settings'])
        floor = data['noise_floor']
        length = data.get('length_floor', np.array([]))   # a file without it: no length floor
        amplitude = data.get('amplitude_floor', np.array([]))
        ceiling = data.get('length_ceiling', np.array([]))
        model = cls(n_out, bool(normalize), bool(coupled), restarts, seed,
                    None if floor.size == 0 else floor, max_iter,
                    None if length.size == 0 else length, None if amplitude.size == 0 else amplitude[0],
                    None if ceiling.size == 0 else ceiling)
        for k in TRANSFORM:
            setattr(model, k, data['state' + k])
        model.length_floor_ = data.get('statelength_floor_', model.default_length_floor(model.X_))
        Z, t, y = (data['state' + k] for k in PAIRS)
        model.params_ = check_params({k: data['param_' + k] for k in PARAM_KEYS}, n_out, Z.shape[1])
        model.jitter_ = float(data['jitter'])
        model.last_fit_ok_ = bool(data['last_fit_ok'])
        model.n_evals_, model.fit_time_, model.fit_message_ = 0, 0.0, f'loaded from {path}'
        model._condition(Z, t.astype(np.int64), y)
        if 'sparse_Z' in data:
            noise_var = model.params_['noise'] ** 2 + model.jitter_
            sp = SparsePosterior(model.params_, data['sparse_Z'], noise_var)
            if data['sparse_S'].shape != (sp.Q, sp.Q) or data['sparse_r'].shape != (sp.Q,):
                raise ValueError('sparse statistics do not match the inducing inputs')
            sp.S, sp.r, sp.n_obs = data['sparse_S'], data['sparse_r'], int(data['sparse_n'])
            model.sparse_ = sp
    except (KeyError, ValueError, IndexError, TypeError, LinAlgError) as e:
        raise ValueError(f'{path} is a damaged MOGP file: {e}') from e
    return model
