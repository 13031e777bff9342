"""The online learner's state on disk (.npz, no pickle; written atomically).

It holds the active set, the posterior's transitions, the change detector's scale, the guard
and the GP's own file.
"""
import io
import os
import zipfile
from collections import deque

import numpy as np

from blimp_learning.gp import MOGP
from blimp_learning.online.config import renamed_settings
from blimp_learning.online.transitions import transitions_of

FILE_FORMAT = 'blimp_learning.OnlineLearner/1'


def save(learner, path) -> None:
    """Write ``learner``'s active set and model to ``path`` (.npz, no pickle; atomic)."""
    arrays = {'format': np.array(FILE_FORMAT), 'model_seq': np.array(learner.model_seq),
              'model_output': np.array(learner.config.model_output),
              'previous_action': np.array(learner.config.previous_action)}
    for prefix, rows in (('', learner.active), ('post_', learner.posterior)):
        S, A, S1 = learner.rows(rows)
        t = np.array([tr.t for tr in rows], dtype=float).reshape(-1, 1)
        arrays.update({prefix + 't': t, prefix + 'S': S, prefix + 'A': A, prefix + 'S1': S1})
    # The detector's scale took minutes of flight to learn: a restored learner keeps it.
    arrays.update({'change_' + k: v for k, v in learner.change.state().items()})
    if learner.guarded():
        arrays['gp_weight'] = np.asarray(learner.model.gp_weight)
        arrays['gp_mix'] = np.asarray(learner.model.gp_mix)
    if learner.fitted:   # the GP's own file, embedded: its exact posterior, not just its params
        gp_tmp = f'{path}.gp.tmp'
        learner.model.gp.save(gp_tmp)
        with open(gp_tmp, 'rb') as f:
            arrays['gp'] = np.frombuffer(f.read(), dtype=np.uint8)
        os.remove(gp_tmp)
    tmp = f'{path}.tmp'
    with open(tmp, 'wb') as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def restore(learner, path) -> None:
    """Resume ``learner`` from a file written by :func:`save`; ValueError if it is corrupt or foreign."""
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f'{path}: not a readable learner state ({exc})') from exc
    if str(data.get('format', '')) != FILE_FORMAT:
        raise ValueError(f'{path}: not a learner state file (expected {FILE_FORMAT})')
    saved = renamed_settings({k: str(data[k]) for k in ('model_output', 'target') if k in data})
    if saved.get('model_output') != learner.config.model_output:
        raise ValueError(f'{path}: saved with model_output {saved.get("model_output")}, '
                         f'configured {learner.config.model_output}')
    saved_prev = bool(data['previous_action']) if 'previous_action' in data else False
    if saved_prev != learner.config.previous_action:
        raise ValueError(f'{path}: saved with previous_action {saved_prev}, '
                         f'configured {learner.config.previous_action}')
    S, A, S1, t = data['S'], data['A'], data['S1'], data['t']
    m, prev = learner.config.n_actions, learner.config.previous_action
    if S.shape[1:] != (learner.n_states,) and len(S):
        raise ValueError(f'{path}: states have {S.shape[1]} entries, expected {learner.n_states}')
    learner.active = transitions_of(t, S, A, S1, m, prev)
    if 'post_S' in data:
        post = [data['post_' + k] for k in ('t', 'S', 'A', 'S1')]
        learner.posterior = deque(transitions_of(*post, m, prev))
    change = {k[len('change_'):]: v for k, v in data.items() if k.startswith('change_')}
    if change:
        learner.change.load_state(change)
    learner.model_seq = int(data['model_seq'])
    if 'gp' in data:
        learner.model = learner.new_model()
        gp = MOGP.load(io.BytesIO(data['gp'].tobytes()))
        learner.model.gp = gp
        if 'gp_weight' in data:
            learner.model.gp_weight = data['gp_weight'].astype(float)
        if 'gp_mix' in data:
            learner.model.gp_mix = data['gp_mix'].astype(float)
        learner.sparse = gp.is_sparse
        learner.fitted = True
    learner.target, learner.queue = None, []
