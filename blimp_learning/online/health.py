"""Whether the online learner is learning (docs/architecture.md §6): what it says at ERROR when not.

Three things stop a learner without stopping its loop: every model update failing (the last good
model is kept each time), every target selection failing (no new targets), and a published model
worse than the nominal one on its own held-out check (the guard's cross-validation: the model as
published, its weighted and mixed GP residual on the nominal mean, against the nominal model on
the transitions each block held out). ``problem`` names the reason and the count.
"""
from collections import Counter
from typing import Dict

import numpy as np

#: Consecutive failed model updates or selections, or updates worse than the nominal model, that
#: make a learner that cannot learn (one noisy cross-validation is not yet a verdict).
REPEATED = 3
#: Held-out error above the nominal one by more than this fraction counts as worse (the guard's
#: weight 0 gives the nominal error exactly; rounding must not count).
WORSE = 1e-9


class Health:
    """Consecutive failures per kind ('fit', 'select') and the latest held-out check."""

    def __init__(self):
        self.streak: Counter = Counter()    # consecutive failing cycles per kind ('worse' included)
        self.last: Dict[str, str] = {}      # the latest failure's reason per kind
        self.held_out = ((), ())            # (published, nominal) held-out RMSE per output, the latest

    def record(self, kind: str, failed: bool, reason: str = '') -> None:
        """One attempt of ``kind``: a failure lengthens its streak, a success ends it."""
        if failed:
            self.streak[kind] += 1
            self.last[kind] = reason
        else:
            self.streak[kind] = 0

    def check(self, published: np.ndarray, nominal: np.ndarray) -> None:
        """The held-out RMSE (n,) of the published and of the nominal model after an update."""
        self.held_out = (tuple(map(float, published)), tuple(map(float, nominal)))
        self.record('worse', bool(np.any(np.asarray(published) > np.asarray(nominal) * (1 + WORSE))))

    def problem(self) -> str:
        """Why the learner cannot learn (what follows 'cannot learn: '), with the count; '' while it can."""
        out = []
        for kind, what in (('fit', 'model updates'), ('select', 'target selections')):
            if self.streak[kind] >= REPEATED:
                out.append(f'the last {self.streak[kind]} {what} failed ({self.last[kind]})')
        if self.streak['worse'] >= REPEATED:
            published, nominal = (', '.join(f'{v:.4g}' for v in e) for e in self.held_out)
            out.append(f'the published model is worse than the nominal one on its held-out check '
                       f'(RMSE per output {published} against {nominal}) for {self.streak["worse"]} '
                       f'update{"s" if self.streak["worse"] > 1 else ""}')
        return '; '.join(out)
