"""A config folder for `blimp demo` on the held-out blimp of `blimp experiment settings`.

config/'s four files with sim.yaml's physics set to HELD_OUT (apps/experiments/settings.py) and,
with ``--learning off``, learner.yaml's ``learning: false``: what docs/results/goals/ was flown with.

Run: .venv/bin/python bench/goal_demo_config.py /tmp/cfg_heldout [--learning off]
     blimp demo --duration 600 --goals 300:0.5,360:-0.5,420:0,480:0.8 --config-dir /tmp/cfg_heldout
"""
import argparse
from pathlib import Path

import yaml

from blimp_learning.apps.experiments.settings import HELD_OUT
from blimp_learning.share import config_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('out', type=Path)
    parser.add_argument('--learning', choices=('on', 'off'), default='on')
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in ('sim.yaml', 'learner.yaml', 'controller.yaml', 'recorder.yaml'):
        doc = yaml.safe_load((config_dir() / name).read_text())
        params = next(iter(doc.values()))['ros__parameters']   # the key is /**/<node name>
        if name == 'sim.yaml':
            params.update(HELD_OUT)
        if name == 'learner.yaml':
            params['learning'] = args.learning == 'on'
        (args.out / name).write_text(yaml.safe_dump(doc))
    print(args.out)


if __name__ == '__main__':
    main()
