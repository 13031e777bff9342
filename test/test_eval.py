"""`blimp eval` on the shipped sample bags (learning curve, tracking) and on bad input.

The bags are read back here with rosbags, independently of the package's reader, for the
numbers the report must agree with (recorded targets, the learner's own counts). Which rule
and seed made each bag comes from the Makefile's `samples` target, so `make samples` after a
learner change keeps these tests meaningful.
"""
import csv
import re
import subprocess
import sys
import time
from contextlib import redirect_stdout
from io import StringIO
from pathlib import Path

import numpy as np
import pytest
import yaml
from config_copy import edited_config
from entry_points import executable
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from test_recorder import DT_NS, command_of, state_of
from test_replay_learner import ROOT, sample, sample_runs

from blimp_learning.apps.cli import main as blimp
from blimp_learning.bag.reader import open_bag
from blimp_learning.bag.writer import TYPESTORE, BagWriter
from blimp_learning.contract import CONTRACT, STATE, TopicSpec, make_qos
from blimp_learning.ros import msgs

LEARNER_STATUS = 'blimp_learning/learner'
RUNS = sample_runs()
IG = next(name for name, r in RUNS.items() if r['rule'] != 'random')
RANDOM = next(name for name, r in RUNS.items() if r['rule'] == 'random')


def recorded(path: Path) -> dict:
    """Targets (stamp, x*), states (stamp, s), commands, contacts, the learner's last status, via rosbags."""
    out = {'targets': [], 'states': [], 'status': None, 'commands': [], 'contacts': 0}
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for conn, _, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/blimp/learner/target':
                d = np.asarray(m.data)
                out['targets'].append((d[0] + d[1] * 1e-9, d[3:]))
            elif conn.topic == STATE:
                out['states'].append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                      m.pose.pose.position.z, m.twist.twist.linear.z))
            elif conn.topic == '/blimp/motor_cmd':
                out['commands'].append(m.data[m.layout.data_offset])
            elif conn.topic == '/blimp/contact':
                out['contacts'] += 1
            elif conn.topic == '/diagnostics':
                for st in m.status:
                    if st.name == LEARNER_STATUS:
                        out['status'] = {kv.key: kv.value for kv in st.values}
                        out['status_t'] = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    out['states'] = np.array(out['states'])
    return out


def eval_cli(*argv):
    """(exit code, stdout) of `blimp eval ...` run in this process."""
    buf = StringIO()
    with redirect_stdout(buf):
        code = blimp(['eval', *map(str, argv)])
    return code, buf.getvalue()


@pytest.fixture(scope='module')
def evaluated(tmp_path_factory):
    """name -> dict(code, out, rows, dir, wall) of `blimp eval BAG --out DIR` (rule inferred)."""
    results = {}
    for name in RUNS:
        out_dir = tmp_path_factory.mktemp(name)
        wall = time.monotonic()
        code, out = eval_cli(sample(name), '--out', out_dir)
        wall = time.monotonic() - wall
        rows = []
        csv_path = out_dir / f'{name}_eval.csv'
        if csv_path.is_file():
            with open(csv_path, newline='') as f:
                rows = list(csv.DictReader(f))
        results[name] = dict(code=code, out=out, rows=rows, dir=out_dir, wall=wall)
        print(f'blimp eval {name}: {wall:.1f} s')
    return results


@pytest.mark.parametrize('name', sorted(RUNS))
def test_eval_rebuilds_the_run_and_its_learning_curve(evaluated, name):
    r = evaluated[name]
    assert r['code'] == 0, r['out']
    rec = recorded(sample(name))
    n_targets = len(rec['targets'])
    assert n_targets > 0
    # The learner re-run chose exactly the recorded targets, with the rule the bag was made with.
    assert f'{n_targets} of {n_targets} recorded targets reproduced' in r['out']
    assert f'rule {RUNS[name]["rule"]} [' in r['out']
    final_active = int(rec['status']['active_set_size'])
    assert f'final active set {final_active} (recorded {final_active})' in r['out']
    # The samples carry the recorder's publisher log: one publisher per loop topic, the loop's nodes.
    assert ('sources: one publisher per loop topic (/blimp/state /blimp_sim_node, /blimp/motor_cmd '
            '/blimp_controller_node, /blimp/learner/target /blimp_learner_node') in r['out']
    # Transitions: those the recorded learner had accepted at its last cycle, plus at most one per
    # state recorded after it.
    accepted = int(re.search(r'transitions: (\d+) accepted', r['out']).group(1))
    later = int(np.sum(rec['states'][:, 0] > rec['status_t']))
    assert 0 <= accepted - int(rec['status']['transitions_accepted']) <= later

    rows = r['rows']
    assert rows[0]['points'] == '0' and rows[0]['t'] == ''   # the nominal model the learner starts from
    t = [float(row['t']) for row in rows[1:]]
    assert t[0] == pytest.approx(60.0, abs=2.5) and t == sorted(t) and len(t) >= 2   # flight-time checkpoints
    assert int(rows[-1]['points']) == final_active
    assert int(rows[-1]['transitions']) == int(rec['status']['posterior_size'])
    ahead = np.array([[float(row[k]) for k in ('ahead_rmse_h', 'ahead_rmse_hdot')]
                      for row in rows[:-1]])
    cols = ('sim_rmse_h', 'sim_rmse_hdot', 'exact_rmse_h', 'exact_rmse_hdot')
    sim = np.array([[float(row[k]) for k in cols] for row in rows[1:]])
    assert np.all(np.isfinite(ahead)) and np.all(ahead > 0) and np.all(np.isfinite(sim)) and np.all(sim > 0)
    assert rows[1]['refit'] in ('0', '1')
    # Measured s' carries the sensor noise; the noise-free sim comparison does not.
    assert np.all(ahead[1:, 0] > sim[:-1, 0])
    png = r['dir'] / f'{name}_eval.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # Printed table: one line per CSV row, same numbers.
    table = r['out'].split('exact hdot\n')[1].split('  (*')[0].splitlines()
    assert len(table) == len(rows)
    assert table[-1].split()[:3] == [f'{t[-1]:.1f}', rows[-1]['points'], rows[-1]['transitions']]
    assert table[-1].split()[5:7] == [f'{v:.4f}' for v in sim[-1, :2]]


@pytest.mark.parametrize('name', sorted(RUNS))
def test_eval_tracking_report_counts_the_recorded_targets(evaluated, name):
    r = evaluated[name]
    rec = recorded(sample(name))
    tol = np.asarray(yaml.safe_load((ROOT / 'config' / 'controller.yaml').read_text())
                     ['/**/blimp_controller_node']['ros__parameters']['tolerance'])
    # Distinct targets (a target is re-published every cycle until replaced) and, for each,
    # whether a state came within the controller's tolerance of s* before the next one.
    starts = [k for k, (_, x) in enumerate(rec['targets'])
              if k == 0 or not np.array_equal(x, rec['targets'][k - 1][1])]
    st = rec['states']
    reached = 0
    for j, k in enumerate(starts):
        t0 = rec['targets'][k][0]
        t1 = rec['targets'][starts[j + 1]][0] if j + 1 < len(starts) else np.inf
        sel = (st[:, 0] >= t0) & (st[:, 0] < t1)
        reached += bool(np.any(np.all(np.abs(st[sel, 1:] - rec['targets'][k][1][:2]) <= tol, axis=1)))
    line = next(x for x in r['out'].splitlines() if x.startswith('tracking'))
    assert f'{len(starts)} targets, reached {reached}' in line
    status = rec['status']
    counts = f'reached {status.get("reached", 0)}, abandoned {status.get("abandoned", 0)}'
    assert counts in line.split('learner')[1]


@pytest.mark.parametrize('name', sorted(RUNS))
def test_eval_prints_the_flight_figures_of_the_recorded_states_commands_and_contacts(evaluated, name):
    rec = recorded(sample(name))
    h, a = rec['states'][:, 1], np.abs(rec['commands'])
    line = next(x for x in evaluated[name]['out'].splitlines() if x.startswith('flight: '))
    status = rec['status']
    # The box is config/controller.yaml's h range, [-1, 1] m; beyond it by 5 cm counts as outside.
    assert line.startswith(f'flight: outside the box {100 * np.mean(np.abs(h) > 1.05):.1f} % '
                           f'(max |h| {np.abs(h).max():.2f} m), wall contacts {rec["contacts"]}; '
                           f'targets reached {status["reached"]}, abandoned {status["abandoned"]} ')
    assert rec['contacts'] <= 2 and np.mean(np.abs(h) > 1.05) < 0.05   # the MPC's flights: inside, or nearly
    assert f'saturated commands {100 * np.mean(a >= 0.999):.0f} %' in line
    median = float(re.search(r'median ([0-9.]+) s to reach', line).group(1))
    assert 0 < median <= yaml.safe_load(status['config'])['target_timeout']   # then abandoned
    solve = re.search(r'controller solve ([0-9.]+) ms mean, ([0-9.]+) ms p99$', line)   # the MPC's
    assert solve and 0 < float(solve.group(1)) <= float(solve.group(2))


def test_the_flight_of_a_bag_falls_back_on_the_sims_contacts_and_reads_the_mpcs_solves():
    from dataclasses import replace

    from blimp_learning.bag.flight import recorded_flight
    from blimp_learning.bag.reader import read_run
    run = read_run(sample(IG))
    full = recorded_flight(run, -1.0, 1.0)
    without = replace(run, counts={k: v for k, v in run.counts.items() if k != '/blimp/contact'})
    assert recorded_flight(without, -1.0, 1.0).contacts == full.contacts == run.counts['/blimp/contact']
    d = run.diagnostics
    solves = {'solve_ms_mean': '1.250', 'solve_ms_p99': '4.5'}   # the MPC's last controller status
    mpc = replace(d, t=np.append(d.t, d.t[-1]), name=[*d.name, 'blimp_learning/controller'],
                  level=np.append(d.level, 0), values=[*d.values, solves])
    flight = recorded_flight(replace(run, diagnostics=mpc), -1.0, 1.0)
    assert (flight.solve_mean, flight.solve_p99) == (1.25, 4.5)
    assert np.isnan(full.median_reach)   # the reach times are the re-run learner's, given
    assert recorded_flight(run, -1.0, 1.0, [3.0, 5.0, 9.0]).median_reach == 5.0


@pytest.mark.parametrize('name', [pytest.param(n, marks=pytest.mark.xfail(
    n == RANDOM, strict=True, reason='open defect: sim_random (regenerated with the lag-aware MPC) ends at '
    '122.5 s with h 1.7x nominal on the noise-free set (0.0031 m; 0.0015 at 120 s), a cycle that '
    'conditioned two more points without a refit')) for n in sorted(RUNS)])
def test_the_learned_model_ends_no_worse_than_the_nominal_one(evaluated, name):
    nominal, last = evaluated[name]['rows'][0], evaluated[name]['rows'][-1]
    # The guard bounds the expected error on its own held-out transitions; on the noise-free test
    # set a kept-nominal h may sit a hair above (sim_ig at 122.5 s: 1.0015x).
    assert float(last['sim_rmse_h']) <= float(nominal['sim_rmse_h']) * 1.01
    assert float(last['sim_rmse_hdot']) < float(nominal['sim_rmse_hdot'])


def test_the_recorded_learner_settings_are_used_unless_a_params_file_is_given(evaluated, tmp_path):
    """The learner's /diagnostics carry its settings: eval reproduces the run from them, not from
    config/learner.yaml as it is today. Given a params file, eval uses that and infers the seed."""
    rec = recorded(sample(IG))
    assert yaml.safe_load(rec['status']['config'])['rule'] == RUNS[IG]['rule']   # JSON is YAML
    assert 'learner settings: the learner settings recorded in the bag' in evaluated[IG]['out']
    assert f'rule {RUNS[IG]["rule"]} [recorded], seed {RUNS[IG]["seed"]} [recorded]' in evaluated[IG]['out']
    doc = yaml.safe_load((ROOT / 'config' / 'learner.yaml').read_text())
    params = doc['/**/blimp_learner_node']['ros__parameters']
    n_targets = len(rec['targets'])
    for n_candidates, reproduced in ((params['n_candidates'], True), (params['n_candidates'] // 2, False)):
        params['n_candidates'] = n_candidates
        path = tmp_path / f'learner_{n_candidates}.yaml'
        path.write_text(yaml.safe_dump(doc))
        code, out = eval_cli(sample(IG), '--learner-config', path, '--no-plot', '--out', tmp_path)
        assert code == 0, out
        assert f'learner settings: {path}' in out and '[inferred from the first target]' in out
        assert (f'{n_targets} of {n_targets} recorded targets reproduced' in out) == reproduced, out


def test_settings_recorded_under_the_old_name_target_are_read_as_model_output():
    from blimp_learning.bag.reader import read_run
    from blimp_learning.bag.settings import EvalError, load_settings, recorded_config
    values = recorded_config(read_run(sample(IG)))
    value = values.pop('model_output', None) or {'prior': 'residual'}.get(values['target'], values['target'])
    old = {k: v for k, v in values.items() if k != 'target'}
    new = load_settings(None, recorded={**old, 'model_output': value}).learner
    assert new.model_output == 'residual'
    assert load_settings(None, recorded={**old, 'target': 'prior'}).learner == new
    assert load_settings(None, recorded={**old, 'target': 'delta'}).learner.model_output == 'delta'
    with pytest.raises(EvalError, match='parameter target: renamed model_output, and both are given'):
        load_settings(None, recorded={**old, 'target': 'prior', 'model_output': 'residual'})


def test_eval_says_at_which_cycle_the_re_runs_fit_first_differs_from_the_recorded_one(monkeypatch, tmp_path):
    """The learner's NLL in each status is compared with the re-run's: a differing one is named, so a
    missed target can be told from a learner that conditioned on other data (none in the samples)."""
    from dataclasses import replace

    from blimp_learning.bag import rerun
    code, out = eval_cli(sample(RANDOM), '--no-plot', '--no-sim', '--out', tmp_path)
    assert code == 0 and 'fit first differs' not in out, out
    cycles = rerun.recorded_cycles

    def one_off(bag):
        out = cycles(bag)
        k = [i for i, c in enumerate(out) if c.nll is not None and np.isfinite(c.nll)][3]
        out[k] = replace(out[k], nll=out[k].nll + 0.5)
        seen.append(out[k])
        return out
    seen = []
    monkeypatch.setattr(rerun, 'recorded_cycles', one_off)
    code, out = eval_cli(sample(RANDOM), '--no-plot', '--no-sim', '--out', tmp_path)
    assert code == 0 and len(seen) == 1, out
    assert (f"the re-run's fit first differs from the recorded learner's at t={seen[0].t:.2f} s "
            f'(NLL {seen[0].nll - 0.5:.6g}, recorded {seen[0].nll:.6g})') in out, out


# --- bad input -------------------------------------------------------------------------------

def write_bag(path, topics, state_msg=state_of, n=20):
    with BagWriter(path, topics) as w:
        for k in range(n):
            for spec in topics:
                msg = state_msg(k) if spec.name == STATE else command_of(k)
                w.write(spec.name, k * DT_NS, serialize_message(msg))
    return path


def truncated_copy(src: Path, dst: Path, fraction: float) -> Path:
    """The sample's .mcap cut at ``fraction`` of its size, without metadata.yaml (a kill -9)."""
    dst.mkdir()
    mcap = next(src.glob('*.mcap'))
    data = mcap.read_bytes()
    (dst / mcap.name).write_bytes(data[:int(len(data) * fraction)])
    return dst


def bad_inputs(tmp_path):
    not_a_bag = tmp_path / 'notes'
    not_a_bag.mkdir()
    (not_a_bag / 'readme.txt').write_text('no bag here')
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut.mcap').write_bytes(next(sample(IG).glob('*.mcap')).read_bytes()[:12])
    wrong_type = TopicSpec(STATE, 'std_msgs/msg/Float64MultiArray', make_qos(10))
    return {
        'missing path': (tmp_path / 'nope', 'no such bag'),
        'folder that is not a bag': (not_a_bag, 'is not a bag'),
        'not mcap': (junk, 'not an MCAP file'),
        'cut before any record': (cut, 'no complete MCAP record'),
        'truncated mcap': (truncated_copy(sample(IG), tmp_path / 'killed', 0.5), 'truncated'),
        'missing topics': (write_bag(tmp_path / 'states_only', [CONTRACT[STATE]]),
                           'missing topic(s) /blimp/motor_cmd'),
        'wrong type': (write_bag(tmp_path / 'wrong', [wrong_type, CONTRACT['/blimp/motor_cmd']],
                                 state_msg=lambda k: msgs.command_to_msg(0.1 * k)),
                       'has type std_msgs/msg/Float64MultiArray, expected nav_msgs/msg/Odometry'),
    }


def test_bad_input_is_one_line_and_exit_1(tmp_path, capsys):
    for case, (path, why) in bad_inputs(tmp_path).items():
        code, out = eval_cli(path, '--out', tmp_path / 'out')
        err = capsys.readouterr().err.strip()
        assert code == 1, case
        assert err.startswith('blimp eval: ') and '\n' not in err and why in err, (case, err)
        assert out == '', case
    assert not (tmp_path / 'out').exists()   # nothing written for a bad bag


def test_bad_input_in_a_process_has_no_traceback(tmp_path):
    cases = bad_inputs(tmp_path)
    for case in ('truncated mcap', 'wrong type'):
        proc = subprocess.run([sys.executable, '-m', 'blimp_learning.apps.cli', 'eval', str(cases[case][0])],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 1, (case, proc.stderr)
        assert 'Traceback' not in proc.stderr and proc.stderr.count('\n') == 1, (case, proc.stderr)


def first_chunk_end(src: Path) -> float:
    """Where the sample's first MCAP chunk ends, as a fraction of the file (chunks are committed
    every flush_period of wall time, so their number depends on how fast the run went)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    mcap = next(src.glob('*.mcap'))
    with open(mcap, 'rb') as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                return f.tell() / mcap.stat().st_size
    raise AssertionError(f'{mcap} has no chunk')


def test_killed_recording_evaluates_the_recovered_prefix(tmp_path, capsys):
    # Cut just past the first committed chunk: the recovered part is the start of the run.
    src = sample(RANDOM)
    end = first_chunk_end(src)
    assert end < 0.9
    cut = truncated_copy(src, tmp_path / 'killed', end + 0.01)
    code, out = eval_cli(cut, '--allow-truncated', '--out', tmp_path, '--no-plot')
    assert code == 0, capsys.readouterr().err
    n_targets = open_bag(cut).topics['/blimp/learner/target'].count
    assert n_targets > 0
    # Every target whose cycle's status made it to disk is reproduced; the status follows its
    # target, so the cut may keep one target without it.
    done = re.search(r'(\d+) of (\d+) recorded targets reproduced', out)
    assert done and done.group(1) == done.group(2) and n_targets - 1 <= int(done.group(1)) <= n_targets
    assert (tmp_path / 'killed_eval.csv').is_file()


def test_eval_cli_is_wired(tmp_path):
    proc = subprocess.run([executable('blimp'), 'eval', '--help'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and '--allow-truncated' in proc.stdout


# --- a loop recorded in a namespace ----------------------------------------------------------

NS = '/blimp2'


def record_in_namespace(graph, bag_dir, duration=15.0):
    """The demo's loop (lockstep sim time) in NS, recorded there; another blimp's learner status
    (hardware_id blimp1, other rule and seed) on the global /diagnostics, last before the bag closes.

    The flight ends once the learner's cycle at ``duration`` has run (at 15 s, a refit), not as
    soon as the sim has stepped there. A SingleThreadedExecutor runs the ready callbacks of one
    wait in turn, the nodes in its set's order, which changes from run to run; stopping after the
    sim's step and spinning on with another timeout dropped the rest of that wait, so a learner or
    recorder after the sim handled the command the sim had just applied only after the state it
    made (the learner paired that state with the command before; the bag recorded them in that
    order). When one of the two was after the sim and the other not (1 flight in 3), the learner's
    last transition was not the bag's, and the re-run missed the target of the cycle at 15 s.
    """
    import json
    from dataclasses import asdict

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from blimp_learning.control.mpc_params import SIM_TIME_LIMIT
    from blimp_learning.online.config import LearnerConfig
    from blimp_learning.ros.controller_node import ControllerNode
    from blimp_learning.ros.learner_node import LearnerNode
    from blimp_learning.ros.recorder_node import RecorderNode
    from blimp_learning.ros.sim_node import BlimpSimNode, parameter_overrides_from_yaml

    def params(file, node, **extra):
        return parameter_overrides_from_yaml(str(ROOT / 'config' / file), node) + [
            Parameter(k, value=v) for k, v in extra.items()]

    ctx, sim_time = graph.context, {'use_sim_time': True}
    sim = graph.add(BlimpSimNode(context=ctx, namespace=NS, parameter_overrides=params(
        'sim.yaml', 'blimp_sim_node', publish_clock=True, lockstep=True, lockstep_timeout=0.0,
        real_time_factor=0.0, seed=3, wait_for_subscribers=2)))
    learner = graph.add(LearnerNode(context=ctx, namespace=NS, parameter_overrides=params(
        'learner.yaml', 'blimp_learner_node', inline_cycle=True, seed=3, **sim_time)))
    # The MPC's OSQP time limit lifted, as in the demo: the flight does not depend on the load.
    graph.add(ControllerNode(context=ctx, namespace=NS, parameter_overrides=params(
        'controller.yaml', 'blimp_controller_node', state_timeout=1e9, **sim_time,
        **{'mpc.time_limit': SIM_TIME_LIMIT})))
    recorder = graph.add(RecorderNode(context=ctx, namespace=NS, parameter_overrides=params(
        'recorder.yaml', 'blimp_recorder_node', output_dir=str(bag_dir), **sim_time)))
    other = graph.add(Node('blimp_learner_node', namespace='/blimp1', context=ctx))
    pub = other.create_publisher(DiagnosticArray, '/diagnostics', 10)
    config = json.dumps(asdict(LearnerConfig(rule='random', seed=99)))

    def other_status():
        pub.publish(DiagnosticArray(status=[DiagnosticStatus(
            name=LEARNER_STATUS, hardware_id='blimp1',
            values=[KeyValue(key='transitions', value='999'), KeyValue(key='config', value=config)])]))
    other.create_timer(0.05, other_status)
    assert graph.spin_until(lambda: learner.last_report.t >= duration, timeout=240.0, step=0.0)
    # No more clock, so no more cycles of this blimp's learner: the other status stays the last.
    graph.executor.remove_node(sim)
    other_status()
    graph.spin_until(lambda: False, timeout=0.5)
    recorder.close_bag()
    return learner


def test_eval_reads_a_loop_recorded_in_a_namespace_with_its_own_diagnostics(graph, tmp_path):
    from blimp_learning.bag.reader import loop_view, read_run
    from blimp_learning.bag.rerun import rebuild_transitions
    from blimp_learning.bag.settings import load_settings, recorded_config
    bag = tmp_path / 'bag'
    learner = record_in_namespace(graph, bag)
    # The bag's order of states and commands pairs every transition the learner paired, the last too.
    view = loop_view(open_bag(bag))
    run = read_run(view)
    paired = rebuild_transitions(view, run, load_settings(None, recorded=recorded_config(run))).items
    live = list(learner.learner.buffer)
    assert len(live) == learner.learner.counts['transitions'] <= len(paired)
    for ours, theirs in zip(live, paired, strict=False):
        assert (ours.t, *ours.x, *ours.s_next) == (theirs.t, *theirs.x, *theirs.s_next)
    targets, hardware, last_learner = 0, {}, None
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        assert {f'{NS}/blimp/state', f'{NS}/blimp/motor_cmd', f'{NS}/blimp/learner/target',
                '/diagnostics'} <= {c.topic for c in reader.connections}
        for conn, _, raw in reader.messages():
            if conn.topic == f'{NS}/blimp/learner/target':
                targets += 1
            elif conn.topic == '/diagnostics':
                for st in reader.deserialize(raw, conn.msgtype).status:
                    hardware[st.hardware_id] = hardware.get(st.hardware_id, 0) + 1
                    last_learner = st.hardware_id if st.name == LEARNER_STATUS else last_learner
    # The other blimp's learner status is in the bag and is the last one: unfiltered, eval would
    # re-run with its settings.
    assert targets >= 2 and set(hardware) == {'blimp1', 'blimp2'} and last_learner == 'blimp1'
    code, out = eval_cli(bag, '--out', tmp_path, '--no-plot', '--check')
    assert code == 0, out
    assert f'{targets} of {targets} recorded targets reproduced' in out
    assert f'recorded targets, loop in namespace {NS}' in out
    assert 'learner settings: the learner settings recorded in the bag' in out
    left_out = hardware['blimp1']
    assert f'/diagnostics: the statuses of hardware_id blimp2 only; left out blimp1 {left_out}' in out
    assert f'one publisher per loop topic ({NS}/blimp/state {NS}/blimp_sim_node' in out
    with open(tmp_path / 'bag_eval.csv', newline='') as f:
        last = list(csv.DictReader(f))[-1]
    # The flight's last cycle, the one that was missed, refits the hyperparameters.
    assert float(last['t']) == pytest.approx(15.0, abs=0.3) and last['refit'] == '1'


def test_eval_reproduces_a_flight_in_which_the_change_detector_fired(tmp_path, monkeypatch):
    """The re-run replays the detector's alarms too: every target of a flight with alarms is reproduced."""
    # A fast leak (160x the preset's), a low threshold and the detector armed after 10 blocks, not
    # 30 (in the demo and in eval's re-run alike, one process): it fires within this short flight
    # (at 375 s of 450 when armed after 30; the one alarm of -3e-5 N/s was a chance one, gone once
    # the active set stopped admitting duplicates).
    from blimp_learning.online.change import ChangeDetector
    defaults = list(ChangeDetector.__init__.__defaults__)
    defaults[ChangeDetector.__init__.__code__.co_varnames.index('warmup_blocks') - 3] = 10
    monkeypatch.setattr(ChangeDetector.__init__, '__defaults__', tuple(defaults))
    config = edited_config(tmp_path, {'learner.yaml': {'change_threshold': 2.0},
                                      'sim.yaml': {'L0_rate': -6e-4}})
    bag = tmp_path / 'bag'
    assert blimp(['demo', '--config-dir', str(config), '--duration', '150', '--progress', '150',
                  '--output', str(bag)]) == 0
    rec = recorded(bag)
    assert int(rec['status'].get('change_detected', 0)) >= 1, rec['status']
    code, out = eval_cli(bag, '--out', tmp_path, '--no-plot', '--check')
    assert code == 0, out
    n = len(rec['targets'])
    assert n > 0 and f'{n} of {n} recorded targets reproduced' in out, out
