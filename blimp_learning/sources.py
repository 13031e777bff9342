"""One source per loop topic: from the publishers the ROS graph lists, who is extra, when to hold.

No rclpy. rclpy gives no publisher identity per message (its MessageInfo holds timestamps and
sequence numbers only), but the graph lists every publisher of a topic with its node. A node
looks at the graph at a bounded rate and hands what it saw to ``SourceGuard.check``; the
guard says which topics have more than one publisher (the node then holds its safe
behaviour), names the extra ones, and counts every event. ``SourceLog`` keeps, for the
recorder, every publisher seen per topic and when more than one was seen at once.

Subscribers never count: the node itself and the recorder only listen.
"""
import json
from collections import Counter
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

#: Key of the recorder's publisher list in a bag's metadata.yaml ``custom_data``.
CUSTOM_DATA_KEY = 'blimp_learning/publishers'


@dataclass(frozen=True)
class Publisher:
    """One publisher as the graph lists it."""

    node: str   # fully qualified node name, '/namespace/name'
    gid: str    # endpoint id (hex): two publishers of one node, or two runs of one name, differ


def node_name(namespace: str, name: str) -> str:
    """The fully qualified node name from the graph's namespace and name."""
    return f'{namespace.rstrip("/")}/{name}'


@dataclass(frozen=True)
class Intrusion:
    """A topic with more than one publisher at one look at the graph."""

    topic: str
    publishers: Tuple[Publisher, ...]
    first: Optional[Publisher]   # the publisher seen alone before the others came, if any

    @property
    def extra(self) -> Tuple[Publisher, ...]:
        """The publishers beyond the first (all of them when none was seen alone first)."""
        return tuple(p for p in self.publishers if p != self.first)

    def describe(self) -> str:
        """One line naming the nodes, e.g. '2 publishers on /blimp/motor_cmd: extra /teleop ...'."""
        names = ', '.join(p.node for p in self.extra)
        text = f'{len(self.publishers)} publishers on {self.topic} (expected 1): '
        if self.first is None:
            return text + names
        return text + f'extra {names}; first {self.first.node}'


class SourceGuard:
    """Decides, per topic, whether it has one source; counts intrusions and the checks held.

    ``check(seen)`` takes the publishers of each topic from one look at the graph and returns
    the topics whose verdict changed: ``(topic, intrusion)`` with the Intrusion when a topic
    gained an extra publisher, ``(topic, None)`` when it is back to at most one. A topic
    resumes as soon as one publisher remains (it then becomes the first).
    """

    def __init__(self, topics: Sequence[str]):
        if not topics:
            raise ValueError('SourceGuard: no topics to guard')
        self.topics = tuple(topics)
        self.intrusions: Dict[str, Intrusion] = {}      # topics with more than one publisher now
        self.counts: Counter = Counter()
        self._first: Dict[str, Publisher] = {}          # the sole publisher last seen, per topic
        self._reported: Dict[str, frozenset] = {}       # extra gids already counted, per topic

    @property
    def holding(self) -> bool:
        """True while any guarded topic has more than one publisher."""
        return bool(self.intrusions)

    def intruded(self, topic: str) -> bool:
        """True while ``topic`` has more than one publisher."""
        return topic in self.intrusions

    def check(self, seen: Mapping[str, Sequence[Publisher]]) -> List[Tuple[str, Optional[Intrusion]]]:
        """Update from one look at the graph; return the changed verdicts (see the class)."""
        unknown = set(seen) - set(self.topics)
        if unknown:
            raise ValueError(f'SourceGuard: not guarding {sorted(unknown)}')
        self.counts['checks'] += 1
        changes = []
        for topic in self.topics:
            pubs = tuple(sorted(set(seen.get(topic, ())), key=lambda p: (p.node, p.gid)))
            if len(pubs) <= 1:
                if pubs:
                    self._first[topic] = pubs[0]
                if self.intrusions.pop(topic, None) is not None:
                    self._reported.pop(topic, None)
                    self.counts['cleared'] += 1
                    changes.append((topic, None))
                continue
            first = self._first.get(topic)
            intrusion = Intrusion(topic, pubs, first if first in pubs else None)
            extra = frozenset(p.gid for p in intrusion.extra)
            new = extra - self._reported.get(topic, frozenset())
            self._reported[topic] = extra | self._reported.get(topic, frozenset())
            if topic not in self.intrusions:
                self.counts['intrusions'] += 1
                self.counts[f'intrusions_{topic}'] += 1
            self.counts['extra_publishers'] += len(new)
            if topic not in self.intrusions or self.intrusions[topic] != intrusion:
                changes.append((topic, intrusion))
            self.intrusions[topic] = intrusion
        if self.intrusions:
            self.counts['checks_held'] += 1
        return changes

    def report(self) -> Tuple[str, str, Dict[str, str]]:
        """(level, message, key-values) for /diagnostics: ERROR naming the nodes, or OK."""
        values = {k: str(v) for k, v in sorted(self.counts.items())}
        for topic, intrusion in self.intrusions.items():
            values[f'publishers_{topic}'] = ', '.join(p.node for p in intrusion.publishers)
        if not self.intrusions:
            return 'OK', 'one publisher per topic', values
        return 'ERROR', '; '.join(i.describe() for i in self.intrusions.values()), values


class SourceLog:
    """Every publisher (node name) seen per topic, the most seen at once, and when there were two.

    ``observe(t, seen)`` records one look at the graph at time ``t`` [s]; ``to_json()`` is what
    the recorder stores in the bag, ``from_json()`` what ``blimp eval`` reads back.
    """

    def __init__(self):
        self.nodes: Dict[str, List[str]] = {}
        self.most: Dict[str, int] = {}
        self.multiple: Dict[str, List[List[float]]] = {}   # [t_first, t_last] of each stretch with > 1
        self._open: Dict[str, bool] = {}

    def observe(self, t: float, seen: Mapping[str, Sequence[Publisher]]) -> None:
        """Record the publishers of each topic at time ``t``."""
        for topic, pubs in seen.items():
            names = self.nodes.setdefault(topic, [])
            names += sorted({p.node for p in pubs} - set(names))
            count = len(set(pubs))
            self.most[topic] = max(self.most.get(topic, 0), count)
            if count > 1:
                stretches = self.multiple.setdefault(topic, [])
                if self._open.get(topic):
                    stretches[-1][1] = t
                else:
                    stretches.append([t, t])
            self._open[topic] = count > 1

    def to_json(self) -> str:
        """The log as a JSON object: topic -> {nodes, most_at_once, more_than_one}."""
        return json.dumps({topic: {'nodes': self.nodes[topic], 'most_at_once': self.most[topic],
                                   'more_than_one': self.multiple.get(topic, [])}
                           for topic in sorted(self.nodes)})

    @classmethod
    def from_json(cls, text: str) -> 'SourceLog':
        """The log ``to_json`` wrote; ValueError if ``text`` is not one."""
        try:
            doc = json.loads(text)
            log = cls()
            for topic, entry in doc.items():
                log.nodes[topic] = [str(n) for n in entry['nodes']]
                log.most[topic] = int(entry['most_at_once'])
                log.multiple[topic] = [[float(a), float(b)] for a, b in entry['more_than_one']]
        except (TypeError, ValueError, KeyError, AttributeError) as exc:
            raise ValueError(f'not a publisher log: {exc!r}') from None
        return log

    def crowded(self, topics: Sequence[str]) -> List[str]:
        """The topics of ``topics`` that had more than one publisher at once."""
        return [t for t in topics if self.most.get(t, 0) > 1]
