"""Does the previous command help as a model input? An exact GP on [s, a] against one on [s, a_prev, a].

Flies the numpy closed loop as `blimp experiment settings` does (config/learner.yaml, the two
blimps of experiments.settings, 300 s) and, at 60, 120 and 300 s of flight, fits each model the
same way (the learner's DynamicsModel with the nominal linear mean, its noise and length floors
and restarts; a zero column of the mean for the extra input) on the learner's active set, then
conditions it exactly on every accepted transition flown so far. The models take [s, a],
[s, a_prev, a], and [s, a − a_prev, a] (the same information, rotated: in flight a_prev ≈ a, so
the change of command is the direction the lag acts along). a_prev of a transition is the
command held over the period before it (the loop's own command record). Scored as RMSE / the
nominal model's RMSE, against the noise-free blimp of that moment on three sets:

* held-out: 500 uniform state-actions with the hidden thrust at the steady thrust of the row's
  own command (``loop.held_out_set``), so a_prev = a;
* a_prev ≠ a: the same rows with a_prev uniform in [−1, 1] and the hidden thrust at its steady
  value (the [s, a] model cannot see it);
* flight: the next 60 s of this flight's own state-actions (true state, true hidden thrust and
  lift of each step), what the blimp actually does next.

Beside them, "steady map": the noise-free blimp itself with the hidden thrust at the steady
thrust of a (exact on the held-out set), scored on the two sets where a_prev differs from a:
what ignoring the thrust's history costs a model of [s, a] that is exact at a held command.

``--paired RUNS_CSV`` instead reads the runs.csv of `blimp experiment settings --variant
config: --variant prev:previous_action=true` and writes paired.md beside it: per blimp, flight
time and output, the mean learned/nominal ratio of both variants and the paired comparison.

Run: .venv/bin/python bench/bench_previous_action.py [--seeds 4] [--out DIR] [--paired RUNS_CSV]
"""
import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from blimp_learning.apps.experiments.settings import BLIMPS, flight_loop
from blimp_learning.evaluation.loop import held_out_set
from blimp_learning.evaluation.metrics import rms_error
from blimp_learning.gp import DynamicsModel, LinearMean

CHECKPOINTS = (60.0, 120.0, 300.0)
AHEAD = 60.0
SETS = ('held_out', 'a_prev_random', 'flight')


def fly(seed: int, blimp: dict):
    """One flight to the last checkpoint + AHEAD: the loop, and per step (t, state, L0, a)."""
    loop = flight_loop(seed, blimp)
    config = loop.learner.config
    steps, snapshots = [], {}
    end = CHECKPOINTS[-1] + AHEAD
    while loop.sim.t < end - 1e-9:
        t, state, L0 = loop.sim.t, loop.sim.state.copy(), loop.sim.model.L0
        loop.step()
        steps.append((t, state, L0, loop.record.commands[-1]))
        for c in CHECKPOINTS:
            if c not in snapshots and loop.sim.t >= c - 1e-9:
                snapshots[c] = (list(loop.learner.active), list(loop.learner.buffer), L0)
    return loop, config, steps, snapshots


def with_prev(rows, commands: dict, dt: float):
    """(S, A_prev, A, S1) of transitions whose previous period's command is known."""
    keep = [(tr, commands.get(round(tr.t / dt) - 1)) for tr in rows]
    keep = [(tr, p) for tr, p in keep if p is not None]
    return (np.array([tr.s for tr, _ in keep]), np.array([[p] for _, p in keep]),
            np.array([tr.a for tr, _ in keep]), np.array([tr.s_next for tr, _ in keep]))


#: The models compared: the action inputs each takes from (a_prev, a).
INPUTS = {'s_a': lambda Ap, A: A, 's_aprev_a': lambda Ap, A: np.hstack([Ap, A]),
          's_da_a': lambda Ap, A: np.hstack([A - Ap, A])}


def models(config, active, buffer, commands: dict, lo, hi) -> dict:
    """Each of INPUTS' models: hyperparameters fitted on the active set, conditioned on all."""
    A0, B0 = config.prior()
    side = hi - lo
    out = {}
    for label, inputs in INPUTS.items():
        extra = label != 's_a'   # a_prev (or a − a_prev) has the side of a
        d_side = np.concatenate([side[:2], side[2:], side[2:]]) if extra else side
        kw = dict(restarts=config.restarts, seed=config.seed, noise_floor=config.noise_floor,
                  length_floor=config.length_floor * d_side)
        mean = LinearMean(A0, np.hstack([np.zeros_like(B0), B0]) if extra else B0)
        model = DynamicsModel(2, 2 if extra else 1, output='next', mean=mean, **kw)
        S, Ap, A, S1 = with_prev(active, commands, config.dt)
        model.fit(S, inputs(Ap, A), S1)
        S, Ap, A, S1 = with_prev(buffer, commands, config.dt)
        model.condition(S, inputs(Ap, A), S1)
        out[label] = model
    return out


def score(seed: int, blimp_name: str) -> list:
    """Rows (blimp, seed, t, set, model, h_ratio, hdot_ratio) of one flight."""
    loop, config, steps, snapshots = fly(seed, BLIMPS[blimp_name])
    dt = loop.sim.model.dt
    commands = {k: a for k, (_, _, _, a) in enumerate(steps)}
    lo, hi = np.asarray(config.x_lo), np.asarray(config.x_hi)
    rng = np.random.default_rng(20_000 + seed)
    rows = []
    for c in CHECKPOINTS:
        active, buffer, L0 = snapshots[c]
        fitted = models(config, active, buffer, commands, lo, hi)
        sim = loop.sim.model.replaced(L0=L0)
        X, S1 = held_out_set(sim, 500, seed=10_000 + seed)
        S, A = X[:, :2], X[:, 2:]
        Ap = rng.uniform(-1.0, 1.0, A.shape)
        S1p = sim.step(sim.full_state(S, Ap), A, noise_free=True)[:, :2]
        ahead = [k for k, (t, *_r) in enumerate(steps) if c <= t and t + dt <= c + AHEAD + 1e-9 and k >= 1]
        Sf = np.array([steps[k][1][:2] for k in ahead])
        Af = np.array([[steps[k][3]] for k in ahead])
        Apf = np.array([[steps[k - 1][3]] for k in ahead])
        sims = [loop.sim.model.replaced(L0=steps[k][2]) for k in ahead]
        S1f = np.array([m.step(steps[k][1], Af[i], noise_free=True)[:2]
                        for i, (m, k) in enumerate(zip(sims, ahead, strict=True))])
        steady_f = np.array([m.step(m.full_state(Sf[i], Af[i]), Af[i], noise_free=True)[:2]
                             for i, m in enumerate(sims)])
        inside = np.all((np.hstack([Sf, Af]) >= lo) & (np.hstack([Sf, Af]) <= hi), axis=1)
        sets = {'held_out': (S, A, A, S1, S1), 'a_prev_random': (S, Ap, A, S1p, S1),
                'flight': (Sf[inside], Apf[inside], Af[inside], S1f[inside], steady_f[inside])}
        for name, (Ss, Aps, As, truth, steady) in sets.items():
            nominal = rms_error(config.nominal(Ss, As), truth)
            errors = {label: rms_error(m.predict(Ss, INPUTS[label](Aps, As))[0], truth)
                      for label, m in fitted.items()}
            errors['steady_map'] = rms_error(steady, truth)
            for label, err in errors.items():
                rows.append((blimp_name, seed, c, name, label, *(err / nominal)))
    return rows


def paired_table(runs_csv: Path, base: str = 'config', variant: str = 'prev') -> str:
    """The paired comparison of two variants of a settings runs.csv, as a markdown table."""
    from blimp_learning.apps.experiments.report import paired
    with open(runs_csv) as f:
        runs = list(csv.DictReader(f))
    lines = [f'| blimp | t [s] | output | {base} | {variant} | median {variant}/{base} | {variant} lower in '
             '| Wilcoxon p |', '|---|---|---|---|---|---|---|---|']
    for blimp in dict.fromkeys(r['blimp'] for r in runs):
        for t in sorted({float(r['t']) for r in runs}):
            for key, output in (('h_ratio', 'h'), ('hdot_ratio', 'ḣ')):
                by = {v: {int(r['seed']): float(r[key]) for r in runs
                          if r['blimp'] == blimp and r['variant'] == v and float(r['t']) == t}
                      for v in (base, variant)}
                ratio, p_w, _, lower, n = paired(by[variant], by[base])
                means = [np.mean(list(by[v].values())) for v in (base, variant)]
                lines.append(f'| {blimp} | {t:.0f} | {output} | {means[0]:.2f} | {means[1]:.2f} '
                             f'| {ratio:.2f} | {lower}/{n} | {p_w:.3g} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=4)
    parser.add_argument('--blimps', nargs='+', default=list(BLIMPS), choices=list(BLIMPS))
    parser.add_argument('--out', default='docs/results/settings/previous_action')
    parser.add_argument('--paired', type=Path, default=None, help="a settings runs.csv: write its paired.md")
    args = parser.parse_args(argv)
    if args.paired is not None:
        table = paired_table(args.paired)
        print(table)
        (args.paired.parent / 'paired.md').write_text(
            '# previous_action through the online learner, paired by seed (bench/bench_previous_action.py '
            '--paired)\n\nlearned / nominal RMSE, mean over seeds; the median of the per-seed ratio '
            'prev/config; seeds where prev is lower; two-sided Wilcoxon signed-rank p.\n\n' + table + '\n')
        return 0
    rows = []
    for blimp in args.blimps:
        for seed in range(args.seeds):
            rows += score(seed, blimp)
            print(f'{blimp} seed {seed}: done', file=sys.stderr, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'exact_gp.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['blimp', 'seed', 't', 'set', 'inputs', 'h_ratio', 'hdot_ratio'])
        w.writerows(rows)
    lines = ['| blimp | set | t [s] | [s, a]: h, ḣ | [s, a_prev, a]: h, ḣ (ḣ better in) '
             '| [s, a − a_prev, a]: h, ḣ (ḣ better in) | steady map: h, ḣ |',
             '|---|---|---|---|---|---|---|']
    for blimp in args.blimps:
        for name in SETS:
            for c in CHECKPOINTS:
                r = {lab: np.array([x[5:] for x in rows if x[0] == blimp and x[2] == c and x[3] == name
                                    and x[4] == lab]) for lab in (*INPUTS, 'steady_map')}
                cells = [f'{r["s_a"].mean(axis=0)[0]:.2f}, {r["s_a"].mean(axis=0)[1]:.2f}']
                for lab in ('s_aprev_a', 's_da_a'):
                    mean, wins = r[lab].mean(axis=0), int(np.sum(r[lab][:, 1] < r['s_a'][:, 1]))
                    cells.append(f'{mean[0]:.2f}, {mean[1]:.2f} ({wins}/{len(r[lab])})')
                floor = r['steady_map'].mean(axis=0)
                cells.append(f'{floor[0]:.3f}, {floor[1]:.3f}')
                lines.append(f'| {blimp} | {name} | {c:.0f} | ' + ' | '.join(cells) + ' |')
    table = '\n'.join(lines)
    print(table)
    (out / 'exact_gp.md').write_text(
        '# Exact GP on [s, a] vs [s, a_prev, a] (bench/bench_previous_action.py)\n\n'
        f'{args.seeds} seeds per blimp; RMSE / nominal RMSE, mean over seeds; in brackets the seeds where '
        'the model has the lower ḣ error than the one on [s, a].\n\n' + table + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
