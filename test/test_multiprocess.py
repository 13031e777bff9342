"""The four entry points as separate processes over real DDS (LOCALHOST discovery, own domain)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from blimp_learning.bag.reader import read_run

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def test_entry_points_run_the_loop_and_exit_cleanly_on_sigint(ros_domain, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    cfg = ROOT / 'config'
    bag = tmp_path / 'bag'
    sim_time = ['-p', 'use_sim_time:=true']
    commands = {
        'recorder': ['blimp_recorder_node', '--ros-args', '--params-file', cfg / 'recorder.yaml',
                     '-p', f'output_dir:={bag}', *sim_time],
        'learner': ['blimp_learner_node', '--ros-args', '--params-file', cfg / 'learner.yaml',
                    '-p', f'model_path:={tmp_path / "learner.npz"}', *sim_time],
        'controller': ['blimp_controller_node', '--ros-args', '--params-file', cfg / 'controller.yaml',
                       *sim_time],
        'sim': ['blimp_sim_node', '--ros-args', '--params-file', cfg / 'sim.yaml',
                '-p', 'publish_clock:=true', '-p', 'real_time_factor:=8.0', '-p', 'wait_for_subscribers:=3'],
    }
    procs = {}
    try:
        for name, cmd in commands.items():
            procs[name] = subprocess.Popen([str(BIN / cmd[0]), *map(str, cmd[1:])], env=env,
                                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        time.sleep(12.0)        # ~60-90 simulated seconds once discovery settles
        for name in ('sim', 'controller', 'learner', 'recorder'):
            assert procs[name].poll() is None, f'{name} died: {procs[name].communicate()[0][-2000:]}'
            procs[name].send_signal(signal.SIGINT)
        outputs = {name: p.communicate(timeout=30)[0] for name, p in procs.items()}
        codes = {name: p.returncode for name, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    assert codes == dict.fromkeys(commands, 0), {n: outputs[n][-1500:] for n in commands}
    assert all('Traceback' not in out for out in outputs.values())
    run = read_run(bag)
    assert len(run.states.t) > 100 and len(run.commands.t) > 100
    assert len(run.targets.t) >= 1 and len(run.jacobians.t) >= 1
    assert run.recovery is None                 # closed properly
    assert (tmp_path / 'learner.npz').is_file()  # the learner saved on shutdown
