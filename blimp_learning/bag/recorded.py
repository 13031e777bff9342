"""A recorded run decoded into numpy arrays: one dataclass per contract topic, and ``Run``."""
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np


@dataclass
class States:
    """/blimp/state: ``t`` bag time [s] (N,), ``stamp`` header stamp [s] (N,), ``h`` [m], ``hdot`` [m/s]."""

    t: np.ndarray
    stamp: np.ndarray
    h: np.ndarray
    hdot: np.ndarray

    @property
    def s(self) -> np.ndarray:
        """States stacked as (N, 2) rows [h, ḣ]."""
        return np.column_stack([self.h, self.hdot])


@dataclass
class Commands:
    """/blimp/motor_cmd: ``t`` bag time [s] (N,), ``a`` (N, m)."""

    t: np.ndarray
    a: np.ndarray


@dataclass
class Targets:
    """/blimp/learner/target: ``t``, ``stamp``, ``model_seq`` (N,); ``s_star`` (N, n), ``a_star`` (N, m)."""

    t: np.ndarray
    stamp: np.ndarray
    model_seq: np.ndarray
    s_star: np.ndarray
    a_star: np.ndarray


@dataclass
class Jacobians:
    """/blimp/learner/jacobians: ``t``, ``stamp``, ``model_seq``, ``dt`` (N,); ``A``, ``B``, ``f``.

    ``A`` (N, n, n), ``B`` (N, n, m), ``f`` (N, n): s' ≈ f + A(s − s*) + B(a − a*). ``f_ends``
    (N, 2, n): s' at (s*, a_min), (s*, a_max); ``braking`` (N, 2) toward the ceiling, the floor
    [m/s²]; NaN in a bag recorded before the learner published them.
    """

    t: np.ndarray
    stamp: np.ndarray
    model_seq: np.ndarray
    dt: np.ndarray
    A: np.ndarray
    B: np.ndarray
    f: np.ndarray
    f_ends: np.ndarray
    braking: np.ndarray


@dataclass
class Diagnostics:
    """/diagnostics, one row per DiagnosticStatus: ``t``, ``level`` (N,); ``name``, ``values`` lists.

    /diagnostics is global: ``left_out`` counts, per hardware_id, the statuses of other blimps'
    nodes that were not kept.
    """

    t: np.ndarray
    name: List[str]
    level: np.ndarray
    values: List[Dict[str, str]]
    left_out: Dict[str, int] = field(default_factory=dict)

    def series(self, key: str, name: Optional[str] = None) -> Tuple[np.ndarray, np.ndarray]:
        """(t, value) of one key as floats, rows without a numeric value dropped."""
        t, v = [], []
        for ti, n, vals in zip(self.t, self.name, self.values, strict=True):
            if key in vals and (name is None or n == name):
                try:
                    v.append(float(vals[key]))
                    t.append(ti)
                except ValueError:
                    pass
        return np.asarray(t, float), np.asarray(v, float)


@dataclass
class Run:
    """A recorded run as arrays.

    Times ``t`` are bag timestamps in seconds (the recorder's clock, sim time in sim runs);
    ``stamp`` is the time the publisher put in the message.

    ``rejected`` counts messages per topic that broke the contract and were left out;
    ``recovery`` is the reader's note for a bag that was not closed (else None).
    """

    path: Path
    states: States
    commands: Commands
    targets: Targets
    jacobians: Jacobians
    diagnostics: Diagnostics
    clock: np.ndarray                  # (N, 2): bag time [s], clock value [s]
    counts: Dict[str, int]
    rejected: Dict[str, int] = field(default_factory=dict)
    recovery: Optional[str] = None
