"""Offline evaluation of a recorded run: re-run the learner, learning curve, tracking (no rclpy).

docs/architecture.md §8 (replay): from the state and command topics alone the run's transitions
are rebuilt with the learner's own ``TransitionPairer`` (states and commands fed in recording
order), then an ``OnlineLearner`` with the run's configuration is cycled at the recorded
cycle times, each cycle observing exactly as many transitions as the recorded learner had
(its /diagnostics ``transitions`` count). With the same seed and rule (``infer_seed`` and
``infer_rule`` find them from the recorded targets when the bag does not say) and the same
learner and GP code this reproduces the recorded targets bit for bit, which
``Reproduction.matched`` counts; the model the re-run holds at each active-set size gives the
learning curve:

* against the run's own transitions that never entered the active set (measured s', so the
  error has a floor at the sensor noise), and
* when a simulator model is given, against its noise-free s' on a held-out set of the box
  (``loop.held_out_set``), as ``blimp demo`` reports.

``tracking`` measures the controller: for each distinct target, the time from its publish
stamp to the first state within the controller's tolerance of s*.
"""
import copy
import json
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from blimp_learning import params_file
from blimp_learning.bag import decode
from blimp_learning.bag.run import Run
from blimp_learning.bag.scan import Bag
from blimp_learning.contract import CLOCK, COMMAND, DIAGNOSTICS, STATE
from blimp_learning.learner import RULES, LearnerConfig, OnlineLearner, Publication
from blimp_learning.loop import flight_checkpoints, held_out_set, rmse
from blimp_learning.params_file import ParamsFileError
from blimp_learning.transitions import Transition, TransitionPairer

LEARNER_STATUS = 'blimp_learning/learner'
SIM_STATUS = 'blimp_sim/physics'   # the sim node's settings (its PHYSICS_STATUS)
#: Held-out set of the sim comparison: the size and seed ``blimp demo`` uses.
SIM_TEST_SIZE, SIM_TEST_SEED = 500, 12345


class EvalError(ValueError):
    """A configuration or bag the evaluation cannot use; the message is one line."""


# --- configuration ---------------------------------------------------------------------------

@dataclass
class RunSettings:
    """How the recorded run was configured: learner settings plus node-only periods."""

    learner: LearnerConfig
    retrain_period: float = 2.5
    dt_tolerance: float = 0.2
    tolerance: np.ndarray = field(default_factory=lambda: np.array([0.05, 0.05]))


def _ros_parameters(path: Union[str, Path], node: str) -> dict:
    """The ``ros__parameters`` of ``node`` (after ``/**``) in a ROS params file, as the nodes read them."""
    try:
        values = params_file.node_parameters(path, node)
    except ParamsFileError as exc:
        raise EvalError(str(exc)) from None
    if not values:
        raise EvalError(f'{path}: no parameters for {node}')
    return values


def load_settings(learner_yaml, controller_yaml=None, rule: Optional[str] = None,
                  seed: Optional[int] = None, recorded: Optional[dict] = None) -> RunSettings:
    """RunSettings from the learner's (and controller's) params files, ``rule``/``seed`` overriding.

    ``recorded``: the learner's settings as its /diagnostics carried them (``recorded_config``),
    used instead of ``learner_yaml``.
    """
    values = _ros_parameters(learner_yaml, 'blimp_learner_node') if recorded is None else recorded
    source = learner_yaml if recorded is None else 'the recorded learner config'
    fields = LearnerConfig.__dataclass_fields__
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items() if k in fields}
    if rule is not None:
        kwargs['rule'] = rule
    if seed is not None:
        kwargs['seed'] = seed
    try:
        config = LearnerConfig(**kwargs).validate()
    except (TypeError, ValueError) as exc:
        raise EvalError(f'{source}: {exc}') from None
    settings = RunSettings(config, float(values.get('retrain_period', 2.5)),
                           float(values.get('dt_tolerance', 0.2)))
    if controller_yaml is not None:
        tol = _ros_parameters(controller_yaml, 'blimp_controller_node').get('tolerance')
        if tol is not None:
            settings.tolerance = np.asarray(tol, dtype=float)
    return settings


def sim_model_from_yaml(path):
    """The BlimpHeave model of a sim params file (its preset, then its physics overrides)."""
    from blimp_sim.heave import BlimpHeave
    from blimp_sim.model import ModelError
    values = _ros_parameters(path, 'blimp_sim_node')
    preset = values.get('preset', 'realistic')
    known = set(BlimpHeave.PRESETS.get(preset, {})) - {'seed'}   # noise-free use: no seed
    try:
        return BlimpHeave.from_params({'preset': preset, **{k: v for k, v in values.items() if k in known}})
    except ModelError as exc:
        raise EvalError(f'{path}: {exc}') from None


# --- transitions and cycles ------------------------------------------------------------------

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
    order = [m.topic == STATE for m in bag.messages([STATE, COMMAND])]
    if run.rejected.get(STATE) or run.rejected.get(COMMAND):
        # Messages the reader dropped must still reach the pairer (a bad state resets it).
        states, commands = _decode_each(bag)
    else:
        states = list(zip(run.states.stamp, run.states.s, strict=True))
        commands = list(run.commands.a)
    items, closed = [], []
    si = ci = 0
    for is_state in order:
        if is_state:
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


def recorded_cycles(bag: Bag) -> List[Cycle]:
    """The learner's cycles from its /diagnostics statuses (header stamp, ``transitions``)."""
    cycles = []
    for msg in bag.messages([DIAGNOSTICS]):
        m = bag.decode(msg)
        for st in m.status:
            if st.name != LEARNER_STATUS:
                continue
            values = {kv.key: kv.value for kv in st.values}
            # The node's clock time is now().nanoseconds * 1e-9: the same float from the same ns.
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            try:
                observed = int(values.get('transitions', 0))
            except ValueError:
                observed = None
            cycles.append(Cycle(ns * 1e-9, observed))
    return cycles


def periodic_cycles(tr: Transitions, period: float, t_end: float) -> List[Cycle]:
    """Cycles every ``period`` of the run's clock, for a bag without learner diagnostics."""
    k = np.arange(1, int(np.floor(t_end / period + 1e-9)) + 1)
    return [Cycle(int(round(kk * period * 1e9)) * 1e-9, None) for kk in k]


# --- the re-run ------------------------------------------------------------------------------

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

    @property
    def complete(self) -> bool:
        """True if every recorded target was reproduced (and there was at least one)."""
        return self.compared > 0 and self.matched == self.compared and not self.stopped_early


def _stamp_key(t: float) -> int:
    return int(round(t * 1e6))   # microseconds: stamps and cycle times agree far better than that


def _matches(run: Run, i: int, pub: Optional[Publication]) -> bool:
    """Whether a publication is the recorded target ``i`` (model_seq and x*, to 1e-9)."""
    return (pub is not None and int(run.targets.model_seq[i]) == pub.model_seq
            and np.allclose(run.targets.s_star[i], pub.s_star, rtol=0, atol=1e-9)
            and np.allclose(run.targets.a_star[i], pub.a_star, rtol=0, atol=1e-9))


def _snapshot(learner: OnlineLearner) -> OnlineLearner:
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
    learner = OnlineLearner(LearnerConfig(**{k: getattr(c, k) for k in LearnerConfig.__dataclass_fields__}))
    rec = {_stamp_key(t): i for i, t in enumerate(run.targets.stamp)}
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
        i = rec.get(_stamp_key(cyc.t))
        before = _snapshot(learner) if stop_at_mismatch and i is not None else None
        pub, report = learner.cycle(cyc.t)
        out.cycles += 1
        if pub is not None:
            out.publications.append((cyc.t, pub))
        if i is not None:
            out.compared += 1
            if _matches(run, i, pub):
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
    if curve and c.target == 'prior':   # the nominal model the learner starts from: the curve's origin
        sim = None
        if sim_test is not None:
            X, S1 = sim_test
            sim = _rmse(c.nominal(X[:, :n], X[:, n:]), S1)
        out.prior_error = (_rmse(c.nominal(X_all[:, :n], X_all[:, n:]), S1_all), sim)
    return out


def _curve_point(learner, tr, X_all, S1_all, t, flown, refit, sim_test) -> CurvePoint:
    """The learner's model at cycle time t: next-AHEAD-s, sim and exact-reference errors."""
    n = learner.n_states
    ahead = (tr.closed_at > t) & (tr.closed_at <= t + AHEAD)
    mean = learner.model.predict(X_all[ahead, :n], X_all[ahead, n:])[0] if ahead.any() else np.zeros((0, n))
    sim = exact = None
    if sim_test is not None:
        sim = rmse(learner.model, *sim_test)
    if sim_test is not None and len(learner.buffer) <= EXACT_REFERENCE_MAX:
        ref = copy.deepcopy(learner.model)
        ref.condition(*learner._rows(learner.buffer))
        exact = rmse(ref, *sim_test)
    return CurvePoint(flown, len(learner.active), len(learner.posterior), _rmse(mean, S1_all[ahead]), sim,
                      exact, refit)


def _rmse(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    if len(truth) == 0:
        return np.full(truth.shape[1], np.nan)
    return np.sqrt(np.mean((pred - truth) ** 2, axis=0))


def infer_rule(tr: Transitions, cycles: Sequence[Cycle], settings: RunSettings, run: Run,
               rules: Sequence[str] = RULES, sim_test=None) -> Tuple[str, Reproduction]:
    """The rule whose re-run reproduces the recorded targets, ``rules[0]`` (the configured) first.

    Before the first GP fit every rule draws the same random targets, so a wrong rule shows at
    a model-chosen target. The first rule's re-run stops at its first differing target; the
    others are tried on that one cycle, from the learner as it was just before it (no refit),
    and only those that choose the recorded target there are re-run from the start. The one
    that reproduces every target comes back complete with its learning curve (``sim_test`` as
    in ``rerun``); else the rule that matched longest, with its partial re-run.
    """
    if not rules:
        raise ValueError('infer_rule: no rules to try')

    def trial(rule: str) -> Reproduction:
        s = RunSettings(_with(settings.learner, rule=rule), settings.retrain_period,
                        settings.dt_tolerance, settings.tolerance)
        return rerun(tr, cycles, s, run, sim_test=sim_test, stop_at_mismatch=True)

    first = trial(rules[0])
    best = (rules[0], first)
    if first.complete:
        return best
    others = list(rules[1:])
    if first.before_mismatch is not None:
        i = {_stamp_key(t): k for k, t in enumerate(run.targets.stamp)}[_stamp_key(first.first_mismatch)]
        others = [r for r in others if _cycle_matches(first.before_mismatch, r, first.first_mismatch, run, i)]
    for rule in others:
        rep = trial(rule)
        if rep.complete:
            return rule, rep
        if rep.matched > best[1].matched:
            best = (rule, rep)
    return best


def _cycle_matches(before: OnlineLearner, rule: str, t: float, run: Run, i: int) -> bool:
    learner = _snapshot(before)
    learner.config.rule = rule
    pub, _ = learner.cycle(t)
    return _matches(run, i, pub)


def infer_seed(settings: RunSettings, run: Run, seeds: Sequence[int] = range(1000)) -> Optional[int]:
    """The learner seed that draws the run's first recorded target, the configured one first.

    Until its first fit the learner draws targets at random from its seeded generator, the
    same for every rule, so one cycle of a fresh learner per seed (no fit: microseconds)
    identifies the seed. None if no seed tried draws it (another box, or not this learner).
    """
    if not len(run.targets.t):
        return None
    x0 = np.concatenate([run.targets.s_star[0], run.targets.a_star[0]])
    first = settings.learner.seed
    for seed in [first] + [s for s in seeds if s != first]:
        pub, _ = OnlineLearner(_with(settings.learner, seed=int(seed))).cycle(float(run.targets.stamp[0]))
        if pub is not None and np.allclose(np.concatenate([pub.s_star, pub.a_star]), x0, rtol=0, atol=1e-9):
            return int(seed)
    return None


def _with(config: LearnerConfig, **changes) -> LearnerConfig:
    kwargs = {k: getattr(config, k) for k in LearnerConfig.__dataclass_fields__}
    kwargs.update(changes)
    return LearnerConfig(**kwargs)


def sim_test_set(sim_model):
    """The held-out noise-free set ``blimp demo`` reports on: (X (N, n+m), S1 (N, n))."""
    return held_out_set(sim_model, SIM_TEST_SIZE, seed=SIM_TEST_SEED)


def came_from_sim(bag: Bag) -> bool:
    """True if the run was on sim time (the sim is the only /clock publisher of the contract)."""
    return CLOCK in bag.topics and bag.topics[CLOCK].count > 0


# --- tracking --------------------------------------------------------------------------------

@dataclass
class TargetTrack:
    """One distinct target: publish stamp, x*, and when (if) a state came within tolerance."""

    t: float
    s_star: np.ndarray
    a_star: np.ndarray
    until: float                   # when the next target replaced it (inf: last one)
    reached_at: Optional[float]

    @property
    def time_to_reach(self) -> Optional[float]:
        """Seconds from publish to the first state within tolerance, or None."""
        return None if self.reached_at is None else self.reached_at - self.t


@dataclass
class Tracking:
    """The controller's tracking of the run's targets."""

    targets: List[TargetTrack]
    tolerance: np.ndarray

    @property
    def reached(self) -> int:
        """Targets a state came within tolerance of before the next target."""
        return sum(t.reached_at is not None for t in self.targets)

    @property
    def abandoned(self) -> int:
        """Targets replaced before any state came within tolerance."""
        return sum(t.reached_at is None and np.isfinite(t.until) for t in self.targets)

    @property
    def open(self) -> int:
        """The last target, if the bag ended before it was reached."""
        return sum(t.reached_at is None and not np.isfinite(t.until) for t in self.targets)

    def times(self) -> np.ndarray:
        """Times to reach [s] of the reached targets."""
        return np.array([t.time_to_reach for t in self.targets if t.reached_at is not None], float)


def tracking(run: Run, tolerance) -> Tracking:
    """Per distinct recorded target (consecutive equal x* merged), the time to reach it."""
    tol = np.asarray(tolerance, float)
    tg = run.targets
    x = np.column_stack([tg.s_star, tg.a_star]) if len(tg.t) else np.zeros((0, 3))
    starts = [i for i in range(len(x)) if i == 0 or not np.array_equal(x[i], x[i - 1])]
    st_t, st_s = run.states.stamp, run.states.s
    out = []
    for k, i in enumerate(starts):
        t0 = tg.stamp[i]
        t1 = tg.stamp[starts[k + 1]] if k + 1 < len(starts) else np.inf
        sel = (st_t >= t0) & (st_t < t1)
        close = np.all(np.abs(st_s[sel] - tg.s_star[i]) <= tol, axis=1)
        hit = np.flatnonzero(close)
        out.append(TargetTrack(float(t0), tg.s_star[i], tg.a_star[i], float(t1),
                               float(st_t[sel][hit[0]]) if len(hit) else None))
    return Tracking(out, tol)


def learner_status(run: Run, status_name: str = LEARNER_STATUS) -> Dict[str, str]:
    """The key-values of the last recorded /diagnostics status of that name ({} if none)."""
    d = run.diagnostics
    for name, values in zip(reversed(d.name), reversed(d.values), strict=True):
        if name == status_name:
            return dict(values)
    return {}


def recorded_sim_model(run: Run):
    """The BlimpHeave the sim ran with, from its first /diagnostics physics status; None if absent.

    The first: a run's test set is the physics it started with (a later status may follow a
    ``ros2 param set``). EvalError if the recorded settings do not make a model.
    """
    from blimp_sim.heave import BlimpHeave
    from blimp_sim.model import ModelError
    d = run.diagnostics
    text = next((dict(values).get('config') for name, values in zip(d.name, d.values, strict=True)
                 if name == SIM_STATUS), None)
    if not text:
        return None
    try:
        params = json.loads(text)
        known = set(BlimpHeave.PRESETS.get(params.get('preset'), {})) - {'seed'}   # noise-free use
        return BlimpHeave.from_params({'preset': params['preset'],
                                       **{k: v for k, v in params.items() if k in known}})
    except (ValueError, KeyError, TypeError, AttributeError, ModelError) as exc:
        raise EvalError(f'the sim settings recorded in the bag do not make a model: {exc}') from None


def recorded_config(run: Run) -> Optional[dict]:
    """The learner node's settings from its last /diagnostics status, or None.

    The status carries them as JSON under ``config``; bags from before it, or a value that does
    not parse, give None.
    """
    text = learner_status(run).get('config')
    try:
        values = json.loads(text) if text else None
    except ValueError:
        return None
    return values if isinstance(values, dict) else None


def learner_counts(run: Run) -> Dict[str, int]:
    """The learner's own last reported counts (reached, abandoned, transitions...)."""
    out = {}
    for k, v in learner_status(run).items():
        try:
            out[k] = int(v)
        except ValueError:
            pass
    return out
