"""Read a recorded run (rosbag2 MCAP directory or bare .mcap) into numpy arrays (no ROS package).

Two levels:

* ``open_bag(path) -> Bag`` (``bag.scan``): validates the path and scans the MCAP file(s) once,
  recovering a file cut short; ``Bag.recovery`` says what was recovered.
* ``read_run(path_or_bag) -> Run`` (``bag.recorded``): the contract topics decoded into arrays
  (``bag.decode``), for offline evaluation (transitions, learning curves) without a ROS graph.
* ``loop_view(bag) -> Bag``: a bag recorded in a namespace (``/blimp2/blimp/state``, ...) seen
  with its contract topics under their root names, so the readers above take it as it is.

Every problem with the input is a ``BagError`` whose message is one line naming the path.
"""
from pathlib import Path
from typing import Dict, Sequence, Union

from blimp_learning.bag import decode
from blimp_learning.bag.recorded import Run
from blimp_learning.bag.scan import Bag, BagError, open_bag
from blimp_learning.contract import (
    CLOCK,
    COMMAND,
    CONTACT,
    CONTRACT,
    DIAGNOSTICS,
    JACOBIANS,
    STATE,
    TARGET,
    hardware_id,
)

__all__ = ['Bag', 'BagError', 'Run', 'check_types', 'hardware_id', 'loop_view', 'open_bag', 'read_run']
LOOP_TOPICS = (STATE, COMMAND, TARGET, JACOBIANS)   # the topics of one loop, named at the root


def loop_view(bag: Bag) -> Bag:
    """``bag`` with the contract topics of the namespace they were recorded in under their root names.

    ``Bag.namespace`` of the view says which ('' at the root: ``bag`` itself); ``read_run`` and
    ``bag.rerun`` then keep the /diagnostics statuses of that namespace's nodes only (the topic
    is global: other blimps' statuses are in it). BagError if contract topics of more than one
    namespace are recorded.
    """
    spaces = sorted({name[:-len(root)] for name in bag.topics for root in LOOP_TOPICS if name.endswith(root)})
    if len(spaces) > 1:
        raise BagError(f'{bag.path}: loop topics of {len(spaces)} namespaces recorded '
                       f'({", ".join(ns or "/" for ns in spaces)}); one loop per bag can be read')
    if not spaces or not spaces[0]:
        return bag
    return bag.renamed({spaces[0] + name: name for name in (*LOOP_TOPICS, CONTACT)}, spaces[0])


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
    diagnostics = decode.decode_diagnostics(*bag.raw(DIAGNOSTICS), hardware_id(bag.namespace))
    clock, rejected[CLOCK] = decode.decode_clock(*bag.raw(CLOCK))
    return Run(bag.path, states, commands, targets, jacobians, diagnostics, clock,
               {name: topic.count for name, topic in bag.topics.items()},
               {k: v for k, v in rejected.items() if v}, bag.recovery)
