"""Re-running the recorded learner offline: the run's transitions, its cycles, the re-run (no rclpy).

docs/architecture.md §8 (replay): from the state and command topics alone the run's transitions
are rebuilt with the learner's own ``TransitionPairer`` (states and commands fed in recording
order), then an ``OnlineLearner`` with the run's configuration is cycled at the recorded
cycle times, each cycle observing exactly as many transitions as the recorded learner had
(its /diagnostics ``transitions`` count). With the same seed and rule (``bag.inference`` finds
them from the recorded targets when the bag does not say) and the same learner and GP code this
reproduces the recorded targets bit for bit, which ``Reproduction.matched`` counts; the model
the re-run holds at each flight-time checkpoint gives the learning curve:

* against the run's own transitions of the next AHEAD seconds, not yet seen (measured s', so
  the error has a floor at the sensor noise), and
* when a simulator model is given, against its noise-free s' on a held-out set of the box
  (``loop.held_out_set``), as ``blimp demo`` reports.
"""
import copy
from collections import deque
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from blimp_learning.bag import decode
from blimp_learning.bag.recorded import Run
from blimp_learning.bag.scan import Bag
from blimp_learning.bag.settings import LEARNER_STATUS, RunSettings, with_changes
from blimp_learning.contract import CLOCK, COMMAND, CONTACT, DIAGNOSTICS, STATE, contact_of, hardware_id
from blimp_learning.evaluation.loop import (
    FLIGHT_TEST_SEED,
    FLIGHT_TEST_SIZE,
    flight_checkpoints,
    held_out_set,
    rmse,
)
from blimp_learning.evaluation.metrics import rms_error
from blimp_learning.online.learner import OnlineLearner
from blimp_learning.online.reports import Publication
from blimp_learning.online.transitions import Transition, TransitionPairer

#: Held-out set of the sim comparison: the size and seed ``blimp demo`` uses.
SIM_TEST_SIZE, SIM_TEST_SEED = FLIGHT_TEST_SIZE, FLIGHT_TEST_SEED


@dataclass
class Transitions:
    """The run's transitions and, per transition, the stamp of the state that closed it."""

    items: List[Transition]
    closed_at: np.ndarray
    rejected: Dict[str, int]

    def __len__(self) -> int:
        return len(self.items)


def rebuild_transitions(bag: Bag, run: Run, settings: RunSettings) -> Transitions:
    """Pair states and commands in recording order, as the learner node's pairer did."""
    c = settings.learner
    pairer = TransitionPairer(c.dt, settings.dt_tolerance, c.x_lo, c.x_hi, c.n_actions)
    order = [m.topic for m in bag.messages([STATE, COMMAND, CONTACT])]
    contacts = (contact_of(bag.decode(m)) for m in bag.messages([CONTACT]))   # a wall touched: refused
    if run.rejected.get(STATE) or run.rejected.get(COMMAND):
        # Messages the reader dropped must still reach the pairer (a bad state resets it).
        states, commands = _decode_each(bag)
    else:
        states = list(zip(run.states.stamp, run.states.s, strict=True))
        commands = list(run.commands.a)
    items, closed = [], []
    si = ci = 0
    for topic in order:
        if topic == CONTACT:
            pairer.on_contact(next(contacts))
        elif topic == STATE:
            t, s = states[si]
            si += 1
            tr = pairer.on_state(t, s)
            if tr is not None:
                items.append(tr)
                closed.append(t)
        else:
            pairer.on_command(commands[ci])
            ci += 1
    return Transitions(items, np.asarray(closed, float), dict(pairer.rejected))


def _decode_each(bag: Bag) -> Tuple[list, list]:
    states, commands = [], []
    for msg in bag.messages([STATE, COMMAND]):
        m = decode.deserialize(msg.data, msg.msgtype)
        if msg.topic == STATE:   # a bad state is NaN: it resets the pairing, as in the node
            states.append(decode.state_of(m))
        else:
            commands.append(np.full(1, np.nan) if m is None else decode.command_of(m))
    return states, commands


@dataclass
class Cycle:
    """One learner cycle: its clock time and how many transitions the learner had observed."""

    t: float
    observed: Optional[int]   # None: unknown, take every transition closed by t
    nll: Optional[float] = None   # the learner's reported NLL (NaN before a fit), None if not recorded


def recorded_cycles(bag: Bag) -> List[Cycle]:
    """The learner's cycles from its /diagnostics statuses (header stamp, ``transitions``).

    Only the statuses of the learner in the bag's namespace (``reader.loop_view``).
    """
    cycles = []
    ours = hardware_id(bag.namespace)
    for msg in bag.messages([DIAGNOSTICS]):
        m = bag.decode(msg)
        for st in m.status:
            if st.name != LEARNER_STATUS or st.hardware_id != ours:
                continue
            values = {kv.key: kv.value for kv in st.values}
            # The node's clock time is now().nanoseconds * 1e-9: the same float from the same ns.
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            try:
                observed = int(values.get('transitions', 0))
            except ValueError:
                observed = None
            cycles.append(Cycle(ns * 1e-9, observed, _float(values.get('nll'))))
    return cycles


def _float(text: Optional[str]) -> Optional[float]:
    """A status value as the float it was written from (str of a float round-trips), else None."""
    try:
        return None if text is None else float(text)
    except ValueError:
        return None


def periodic_cycles(tr: Transitions, period: float, t_end: float) -> List[Cycle]:
    """Cycles every ``period`` of the run's clock, for a bag without learner diagnostics."""
    k = np.arange(1, int(np.floor(t_end / period + 1e-9)) + 1)
    return [Cycle(int(round(kk * period * 1e9)) * 1e-9, None) for kk in k]


#: Seconds of flight after a checkpoint whose transitions the model there is scored on.
AHEAD = 60.0
#: The exact all-data reference is computed up to this many transitions (O(N³): 4000 take ~10 s).
EXACT_REFERENCE_MAX = 4000


@dataclass
class CurvePoint:
    """The re-run model at a flight-time checkpoint (``loop.flight_checkpoints``)."""

    t: float                       # flight time [s]: since the run's first transition
    points: int                    # active set
    transitions: int               # transitions the posterior holds
    heldout: np.ndarray            # (n,) RMSE on the transitions of the next AHEAD s (not yet seen)
    sim: Optional[np.ndarray]      # (n,) RMSE against the noise-free sim, or None
    exact: Optional[np.ndarray]    # (n,) sim RMSE of the exact all-data reference, or None
    refit: bool = False


@dataclass
class Reproduction:
    """The offline re-run of the learner and how it compares with the recorded targets."""

    rule: str
    seed: int
    cycles: int
    publications: List[Tuple[float, Publication]]
    learner: OnlineLearner
    compared: int = 0              # recorded targets that had an offline cycle at their stamp
    matched: int = 0               # of those, identical model_seq and x* (to 1e-9)
    first_mismatch: Optional[float] = None
    stopped_early: bool = False
    curve: List[CurvePoint] = field(default_factory=list)
    prior_error: Optional[Tuple[np.ndarray, Optional[np.ndarray]]] = None
    before_mismatch: Optional[OnlineLearner] = None   # stopped early: the learner just before it
    # (t, recorded, re-run) NLL at the first cycle whose fit is not the recorded learner's: the two
    # conditioned on other data (or settings) there, which a mismatch of targets alone does not say.
    nll_differs: Optional[Tuple[float, float, float]] = None

    @property
    def complete(self) -> bool:
        """True if every recorded target was reproduced (and there was at least one)."""
        return self.compared > 0 and self.matched == self.compared and not self.stopped_early


def stamp_key(t: float) -> int:
    """A stamp or cycle time as whole microseconds: the two agree far better than that."""
    return int(round(t * 1e6))


def matches_target(run: Run, i: int, pub: Optional[Publication]) -> bool:
    """Whether a publication is the recorded target ``i`` (model_seq and x*, to 1e-9)."""
    return (pub is not None and int(run.targets.model_seq[i]) == pub.model_seq
            and np.allclose(run.targets.s_star[i], pub.s_star, rtol=0, atol=1e-9)
            and np.allclose(run.targets.a_star[i], pub.a_star, rtol=0, atol=1e-9))


def snapshot(learner: OnlineLearner) -> OnlineLearner:
    """A deep copy of the learner without its transition buffer (a cycle never reads it)."""
    buffer, learner.buffer = learner.buffer, deque(maxlen=1)
    try:
        return copy.deepcopy(learner)
    finally:
        learner.buffer = buffer


def rerun(tr: Transitions, cycles: Sequence[Cycle], settings: RunSettings, run: Run,
          sim_test=None, stop_at_mismatch: bool = False, curve: bool = True) -> Reproduction:
    """Re-run an OnlineLearner on the bag's transitions at its cycles; compare and measure.

    ``sim_test``: (X, S1) held-out noise-free set, or None. ``stop_at_mismatch``: stop at the
    first recorded target not reproduced, keeping the learner as it was just before that cycle
    (``before_mismatch``), so that other rules can be tried on that one cycle.
    """
    c = settings.learner
    learner = OnlineLearner(with_changes(c))
    rec = {stamp_key(t): i for i, t in enumerate(run.targets.stamp)}
    out = Reproduction(c.rule, c.seed, 0, [], learner)
    n = learner.n_states
    X_all = np.array([t.x for t in tr.items]).reshape(len(tr), -1)
    S1_all = np.array([t.s_next for t in tr.items]).reshape(len(tr), n)
    t_first = tr.items[0].t if len(tr) else 0.0
    t_end = tr.closed_at[-1] - t_first if len(tr) else 0.0
    checkpoints = flight_checkpoints(t_end) if len(tr) else []
    fed = 0
    for k, cyc in enumerate(cycles):
        upto = cyc.observed
        if upto is None:
            upto = int(np.searchsorted(tr.closed_at, cyc.t, 'right'))
        upto = min(upto, len(tr))
        while fed < upto:
            learner.observe(tr.items[fed])
            fed += 1
        i = rec.get(stamp_key(cyc.t))
        before = snapshot(learner) if stop_at_mismatch and i is not None else None
        pub, report = learner.cycle(cyc.t)
        out.cycles += 1
        if out.nll_differs is None and cyc.nll is not None and not _same(cyc.nll, report.nll):
            out.nll_differs = (cyc.t, cyc.nll, float(report.nll))
        if pub is not None:
            out.publications.append((cyc.t, pub))
        if i is not None:
            out.compared += 1
            if matches_target(run, i, pub):
                out.matched += 1
            elif out.first_mismatch is None:
                out.first_mismatch = cyc.t
                if stop_at_mismatch:
                    out.stopped_early, out.before_mismatch = True, before
                    return out
        flown = cyc.t - t_first
        last = k == len(cycles) - 1
        if curve and checkpoints and (flown >= checkpoints[0] - 1e-9 or last) and learner.fitted:
            while checkpoints and flown >= checkpoints[0] - 1e-9:
                checkpoints.pop(0)
            out.curve.append(_curve_point(learner, tr, X_all, S1_all, cyc.t, flown, report.refit, sim_test))
    if curve and c.model_output == 'residual':   # the nominal model the learner starts from: the origin
        sim = None
        if sim_test is not None:
            X, S1 = sim_test
            sim = rms_error(c.nominal(X[:, :n], X[:, n:]), S1)
        out.prior_error = (rms_error(c.nominal(X_all[:, :n], X_all[:, n:]), S1_all), sim)
    return out


def _same(a: float, b: float) -> bool:
    """Equal floats, NaN equal to NaN (no fit on either side)."""
    return a == b or (np.isnan(a) and np.isnan(b))


def _curve_point(learner, tr, X_all, S1_all, t, flown, refit, sim_test) -> CurvePoint:
    """The learner's model at cycle time t: next-AHEAD-s, sim and exact-reference errors."""
    n = learner.n_states
    ahead = (tr.closed_at > t) & (tr.closed_at <= t + AHEAD)
    mean = learner.model.predict(X_all[ahead, :n], X_all[ahead, n:])[0] if ahead.any() else np.zeros((0, n))
    sim = exact = None
    if sim_test is not None:
        sim = rmse(learner.model, *sim_test)
    if sim_test is not None and len(learner.buffer) <= EXACT_REFERENCE_MAX:
        exact = rmse(learner.exact_reference(), *sim_test)
    return CurvePoint(flown, len(learner.active), len(learner.posterior), rms_error(mean, S1_all[ahead]), sim,
                      exact, refit)


def sim_test_set(sim_model):
    """The held-out noise-free set ``blimp demo`` reports on: (X (N, n+m), S1 (N, n))."""
    return held_out_set(sim_model, SIM_TEST_SIZE, seed=SIM_TEST_SEED)


def came_from_sim(bag: Bag) -> bool:
    """True if the run was on sim time (the sim is the only /clock publisher of the contract)."""
    return CLOCK in bag.topics and bag.topics[CLOCK].count > 0
