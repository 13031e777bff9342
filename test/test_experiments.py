"""`blimp experiment`: smoke runs write their files, errors are clear, the report's statistics."""
import csv
import json
import sys

import numpy as np
import pytest

from blimp_learning.apps.cli import main
from blimp_learning.apps.experiments.report import paired, points_to_reach, verdict

PNG = b'\x89PNG\r\n\x1a\n'


def read_csv(path):
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def test_blimp_smoke_run_writes_csv_pngs_and_summary(tmp_path, capsys):
    out = tmp_path / 'blimp'
    assert main(['experiment', 'blimp', '--quick', '--seeds', '1', '--budget', '6', '--max-iter', '20',
                 '--out', str(out)]) == 0
    assert 'seed 0 (1/1)' in capsys.readouterr().err         # the per-seed progress line
    rows = read_csv(out / 'runs.csv')
    methods = ('ig', 'random', 'indep-random')
    assert {r['method'] for r in rows} == set(methods)
    for name in methods:
        ns = [int(r['n_points']) for r in rows if r['method'] == name]
        assert ns[0] == 4 and ns[-1] == 6 and ns == sorted(ns)
    for r in rows:
        for key in ('rmse_test4_h', 'rmse_test4_hdot', 'rmse_test200_h', 'rmse_test200_hdot'):
            assert 0 < float(r[key]) < 10
    # The same initial points and model for the two MOGP rows: identical errors at 4 points.
    first = {r['method']: r for r in rows if r['n_points'] == '4'}
    assert first['ig']['rmse_test200_h'] == first['random']['rmse_test200_h']
    assert first['ig']['rmse_test200_h'] != first['indep-random']['rmse_test200_h']
    for png in ('rmse.png', 'rmse_all.png', 'points.png'):
        assert (out / png).read_bytes()[:8] == PNG
    text = (out / 'summary.md').read_text()
    assert '## RMSE at 6 points' in text and '| MOGP + random |' in text and 'Wilcoxon' in text
    assert 'Points needed to reach the reference error' in text
    assert json.loads((out / 'run.json').read_text())['seeds'] == 1
    # --report-only redraws the same summary from the files.
    (out / 'summary.md').unlink()
    assert main(['experiment', 'blimp', '--report-only', '--out', str(out)]) == 0
    assert (out / 'summary.md').read_text() == text


def test_length_floor_reaches_the_fits_and_the_report(tmp_path):
    finals = {}
    for floor in (None, 0.5):
        out = tmp_path / f'floor_{floor}'
        argv = ['experiment', 'blimp', '--quick', '--seeds', '1', '--budget', '8', '--max-iter', '20',
                '--methods', 'random', '--out', str(out)]
        argv += [] if floor is None else ['--length-floor', str(floor)]
        assert main(argv) == 0
        finals[floor] = read_csv(out / 'runs.csv')[-1]['rmse_test200_h']
        assert json.loads((out / 'run.json').read_text())['length_floor'] == floor
        assert ('length floor 0.5 of each box side' in (out / 'summary.md').read_text()) == (floor == 0.5)
    assert finals[None] != finals[0.5]     # the same points, other fits


def test_cartpole_smoke_run_reports_in_the_papers_units(tmp_path):
    out = tmp_path / 'cp'
    assert main(['experiment', 'cartpole', '--quick', '--seeds', '1', '--budget', '9', '--max-iter', '10',
                 '--methods', 'grid', '--out', str(out)]) == 0
    rows = read_csv(out / 'runs.csv')
    assert [int(r['n_points']) for r in rows] == [8, 9]
    assert 'x [cm], xdot [cm/s], theta [rad], thetadot [rad/s]' in (out / 'summary.md').read_text()
    # The grid pool is the lattice: the picked point sits on it (4 levels per axis of the box).
    pts = read_csv(out / 'points.csv')
    x = float(pts[-1]['x'])
    assert min(abs(x - g) for g in np.linspace(-0.05, 0.05, 4)) < 1e-6


def test_bad_method_and_experiment_names_are_clear_errors(tmp_path, capsys):
    with pytest.raises(SystemExit, match=r"unknown methods \['nope'\]; choose from \['ig'"):
        main(['experiment', 'blimp', '--methods', 'ig,nope', '--out', str(tmp_path)])
    with pytest.raises(SystemExit) as exc:
        main(['experiment', 'blimps'])
    assert exc.value.code == 2 and "invalid choice: 'blimps'" in capsys.readouterr().err
    with pytest.raises(SystemExit, match='--report-only needs'):
        main(['experiment', 'cartpole', '--report-only', '--out', str(tmp_path / 'empty')])


def test_online_is_dispatched_lazily(capsys):
    sys.modules.pop('blimp_learning.apps.experiments.online', None)
    with pytest.raises(SystemExit) as exc:
        main(['experiment', 'blimp', '--help'])
    assert exc.value.code == 0 and 'blimp_learning.apps.experiments.online' not in sys.modules
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(['experiment', 'online', '--help'])
    assert exc.value.code == 0 and '--duration' in capsys.readouterr().out


def test_points_to_reach_and_paired_statistics_on_known_numbers():
    curve = {4: {0: 1.0, 1: 3.0}, 8: {0: 0.5, 1: 0.7}, 12: {0: 0.1, 1: 0.2}}
    assert points_to_reach(curve, 0.6) == 8          # mean at 8 points is 0.6
    assert points_to_reach(curve, 2.0) == 4
    assert points_to_reach(curve, 0.1) is None
    a = {s: 1.0 + 0.1 * s for s in range(10)}
    b = {s: 2.0 * a[s] + 0.01 * s for s in range(10)}
    ratio, p, p_t, wins, k = paired(a, b)
    assert k == 10 and wins == 10 and ratio == pytest.approx(np.median([a[s] / b[s] for s in range(10)]))
    assert p == pytest.approx(2 / 2 ** 10)           # exact two-sided signed-rank p, every sign alike
    assert p_t < 1e-6
    assert verdict(ratio, p) == 'lower' and verdict(1 / ratio, p) == 'higher'
    assert verdict(0.5, 0.2) == 'no significant difference'


def test_rules_smoke_run_writes_runs_summary_and_plot(tmp_path):
    out = tmp_path / 'rules'
    assert main(['experiment', 'rules', '--quick', '--seeds', '2', '--rules', 'paper', 'mi', 'random',
                 '--out', str(out)]) == 0
    rows = read_csv(out / 'runs.csv')
    outputs = {'blimp': {'h', 'hdot'}, 'held-out': {'h', 'hdot'},
               'cartpole': {'x', 'xdot', 'theta', 'thetadot'}}
    final = {'blimp': 8, 'held-out': 8, 'cartpole': 12}      # quick: 4 points past the initial ones
    for system, names in outputs.items():
        mine = [r for r in rows if r['system'] == system]
        assert {r['output'] for r in mine} == names
        assert {r['rule'] for r in mine} == {'paper', 'mi', 'random'}
        assert {r['seed'] for r in mine} == {'100', '101'}
        assert {int(r['n_points']) for r in mine} == {final[system]}
        assert all(0 < float(r['rmse']) < 100 for r in mine)
    # The held-out blimp is another system: the same seed's initial points, other errors.
    err = {(r['system'], r['rule'], r['seed'], r['output']): r['rmse'] for r in rows}
    assert err[('blimp', 'random', '100', 'h')] != err[('held-out', 'random', '100', 'h')]
    text = (out / 'summary.md').read_text()
    assert 'Chosen: **' in text and '## held-out' in text and '## cartpole' in text
    assert "'k_T': 0.35" in text                                # the held-out constants are stated
    assert (out / 'ratios.png').read_bytes()[:8] == PNG
    (out / 'summary.md').unlink()
    assert main(['experiment', 'rules', '--report-only', '--out', str(out)]) == 0
    assert (out / 'summary.md').read_text() == text


def test_rules_choice_never_loses_significantly_and_is_best_on_average():
    from blimp_learning.apps.experiments.rules import choose, compare, score
    rows = []
    for seed in range(10):
        for system in ('a', 'b'):
            base = 1.0 + 0.1 * seed
            # steady: 0.9 of random on both systems; bold: 0.5 on a but 1.2 (every seed) on b.
            jitter = 1.0 + 0.01 * (seed % 3)
            bold = 0.5 if system == 'a' else 1.2
            for rule, factor in (('random', 1.0), ('steady', 0.9 * jitter), ('bold', bold * jitter)):
                rows.append({'system': system, 'rule': rule, 'seed': seed, 'n_points': 20, 'output': 'y',
                             'rmse': base * factor})
    cells = compare(rows)
    assert {c['rule'] for c in cells} == {'steady', 'bold'}       # random is the reference
    scores = score(cells)
    assert scores['bold']['mean_ratio'] < scores['steady']['mean_ratio']    # sqrt(0.6) < 0.9
    assert scores['bold']['losses'] == 1 and scores['steady']['losses'] == 0
    assert scores['steady']['wins'] == 2
    assert choose(scores) == 'steady'


def test_rules_needs_random_and_report_only_needs_its_files(tmp_path):
    with pytest.raises(SystemExit, match="must include 'random'"):
        main(['experiment', 'rules', '--quick', '--rules', 'mi', '--out', str(tmp_path)])
    with pytest.raises(SystemExit, match='--report-only needs'):
        main(['experiment', 'rules', '--report-only', '--out', str(tmp_path / 'empty')])


def test_settings_lift_step_scores_after_the_step_and_reports_alarms_and_delays():
    from blimp_learning.apps.experiments.settings import detection_lines, fly, parse_lift_step
    assert parse_lift_step('300:-0.03') == (300.0, -0.03)
    for bad in ('300', 'x:1', '0:0.1'):
        with pytest.raises(SystemExit, match='--lift-step'):
            parse_lift_step(bad)
    rows, alarms = fly(0, {}, 70.0, {'change_threshold': 0.0}, (40.0, -0.05))
    assert [r[0] for r in rows] == [40.0, 50.0, 60.0, 70.0] and alarms == []
    assert all(np.all(np.isfinite(r[1:])) for r in rows)
    # one alarm before the step in 2 flights of 300 s before it: 6 per hour; delays 50 and 100 s
    lines = detection_lines({('realistic', 'on'): [[10.0, 350.0], [400.0]]}, 600.0, 300.0)
    assert lines[-1] == '| realistic | on | 6.00 (1 in 2 flights) | 2 of 2 | 75.0, 100.0 |'
    lines = detection_lines({('held-out', 'on'): [[]]}, 3600.0, None)
    assert lines[-1] == '| held-out | on | 0.00 (0 in 1 flights) | - | - |'
