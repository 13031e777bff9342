"""Who published the loop topics of a recorded run, and whether any had more than one source (no rclpy).

Two records, either may be missing: the recorder's publisher log in metadata.yaml's
``custom_data`` (``sources.SourceLog``; absent when the recorder was killed or predates it),
and the ERROR statuses the one-source checks of the sim, controller and learner published
on /diagnostics (``*/sources``), which are in the bag up to its last chunk.
"""
from collections import Counter
from dataclasses import dataclass, field
from typing import Dict, List, Optional

from blimp_learning.bag.reader import LOOP_TOPICS
from blimp_learning.bag.recorded import Run
from blimp_learning.bag.scan import Bag
from blimp_learning.sources import CUSTOM_DATA_KEY, SourceLog

ERROR = 2   # diagnostic_msgs/DiagnosticStatus.ERROR


@dataclass
class Provenance:
    """The publishers of the run's loop topics as far as the bag says."""

    log: Optional[SourceLog]                  # the recorder's log, None if the bag has none
    note: str = ''                            # why there is no log
    topics: tuple = LOOP_TOPICS               # the loop topics as recorded (in the run's namespace)
    crowded: List[str] = field(default_factory=list)   # loop topics with > 1 publisher at once
    guard_errors: Dict[str, int] = field(default_factory=dict)  # ERROR statuses per check name

    @property
    def more_than_one(self) -> bool:
        """True when the recorder or a node's check saw more than one source on a loop topic."""
        return bool(self.crowded or self.guard_errors)

    def describe(self) -> str:
        """One line for `blimp eval`."""
        parts = []
        for topic in self.crowded:
            when = ', '.join(f'{a:.1f}-{b:.1f} s' for a, b in self.log.multiple.get(topic, [])[:5])
            parts.append(f'{topic}: {self.log.most[topic]} at once ({", ".join(self.log.nodes[topic])})'
                         + (f' at t {when}' if when else ''))
        if self.guard_errors:
            errors = sorted(self.guard_errors.items())
            parts.append('ERROR statuses ' + ', '.join(f'{name} {n}' for name, n in errors))
        if parts:
            return 'MORE THAN ONE SOURCE on a loop topic: ' + '; '.join(parts)
        if self.log is None:
            return f'publishers not recorded ({self.note}); no node reported more than one source'
        names = ', '.join(f'{t} {" ".join(self.log.nodes[t]) or "-"}'
                          for t in self.topics if t in self.log.nodes)
        return f'one publisher per loop topic ({names})'


def provenance(bag: Bag, run: Run) -> Provenance:
    """What ``bag`` and its /diagnostics say about the sources of the loop topics.

    The recorder logs the topics by their recorded names: in ``Bag.namespace``'s.
    """
    custom = (bag.metadata or {}).get('custom_data') or {}
    log, note = None, 'no metadata.yaml' if bag.metadata is None else 'no publisher log in metadata.yaml'
    if CUSTOM_DATA_KEY in custom:
        try:
            log = SourceLog.from_json(str(custom[CUSTOM_DATA_KEY]))
        except ValueError as exc:
            note = f'unreadable publisher log: {exc}'
    d = run.diagnostics
    errors = Counter(name for name, level in zip(d.name, d.level, strict=True)
                     if name.endswith('/sources') and level == ERROR)
    topics = tuple(bag.namespace + t for t in LOOP_TOPICS)
    return Provenance(log, '' if log else note, topics, log.crowded(topics) if log else [], dict(errors))
