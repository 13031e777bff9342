"""Read a recorded run (rosbag2 MCAP directory or bare .mcap) into numpy arrays (no ROS package).

Two levels:

* ``open_bag(path) -> Bag`` (``bag.scan``): validates the path and scans the MCAP file(s) once,
  recovering a file cut short; ``Bag.recovery`` says what was recovered.
* ``read_run(path_or_bag) -> Run`` (``bag.run``): the contract topics decoded into arrays
  (``bag.decode``), for offline evaluation (transitions, learning curves) without a ROS graph.

Every problem with the input is a ``BagError`` whose message is one line naming the path.
"""
from pathlib import Path
from typing import Dict, Sequence, Union

from blimp_learning.bag import decode
from blimp_learning.bag.run import Run
from blimp_learning.bag.scan import Bag, BagError, open_bag
from blimp_learning.contract import CLOCK, COMMAND, CONTRACT, DIAGNOSTICS, JACOBIANS, STATE, TARGET

__all__ = ['Bag', 'BagError', 'Run', 'check_types', 'open_bag', 'read_run']


def check_types(bag: Bag, require: Sequence[str] = ()) -> None:
    """BagError if a contract topic has another type, or a ``require``d one is absent or empty."""
    for name, topic in bag.topics.items():
        spec = CONTRACT.get(name)
        if spec is not None and topic.msgtype != spec.msgtype:
            raise BagError(f'{bag.path}: topic {name} has type {topic.msgtype}, expected {spec.msgtype}')
    missing = [name for name in require if name not in bag.topics]
    if missing:
        have = ', '.join(sorted(bag.topics)) or 'none'
        raise BagError(f'{bag.path}: missing topic(s) {", ".join(missing)} (bag has: {have})')
    empty = [name for name in require if bag.topics[name].count == 0]
    if empty:
        raise BagError(f'{bag.path}: no messages on {", ".join(empty)}')


def read_run(bag: Union[str, Path, Bag], require: Sequence[str] = (STATE, COMMAND)) -> Run:
    """Decode the contract topics of a bag into arrays (see ``Run``); BagError on bad input.

    ``require``: topics that must be present with at least one message.
    """
    if not isinstance(bag, Bag):
        bag = open_bag(bag)
    check_types(bag, require)
    rejected: Dict[str, int] = {}
    states, rejected[STATE] = decode.decode_states(*bag.raw(STATE))
    commands, rejected[COMMAND] = decode.decode_commands(*bag.raw(COMMAND))
    targets, rejected[TARGET] = decode.decode_targets(*bag.raw(TARGET))
    jacobians, rejected[JACOBIANS] = decode.decode_jacobians(*bag.raw(JACOBIANS))
    diagnostics = decode.decode_diagnostics(*bag.raw(DIAGNOSTICS))
    clock, rejected[CLOCK] = decode.decode_clock(*bag.raw(CLOCK))
    return Run(bag.path, states, commands, targets, jacobians, diagnostics, clock,
               {name: topic.count for name, topic in bag.topics.items()},
               {k: v for k, v in rejected.items() if v}, bag.recovery)
