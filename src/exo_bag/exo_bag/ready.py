"""When the recorder is ready: every publisher it must hear is matched *by its own readers*.

Why the recorder says so itself: its readers are volatile, so a message reaches the bag only if
the recorder's reader has matched the publisher when the message arrives. The nodes' start gates
count the matches their own writers see (``get_subscription_count``): the writer's side. The two
sides of one match are discovered independently, each participant from the other's
announcements, and on a busy machine the reader's side was seen 0.8-1.1 s after the writer's:
the controller's first commands of a lock-step run were published to a recorder that had not
matched them yet, and lost. So the recorder announces on ``/recorder/ready`` (latched) once its
readers have matched

- at least the publishers it was told to expect (``wait_for_publishers``: ``/topic=count``,
  what exo-bringup knows of its graph), and
- every publisher its participant has discovered on a recorded topic, with the recorded type and
  a QoS its reader can match (a publisher the reader can never match is not waited for),

and the nodes that wait for it (``wait_for_recorder``: the plant before its first state, the
gait player before its first sample) start only then, with their own writer-side gates as
before. Publishers that join later (a restarted controller) are not covered: their own gates
(``wait_command_subscribers``) are writer-side only.

Plain functions and a small class (no ROS): :mod:`exo_bag.recorder_node` feeds them the counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence


@dataclass(frozen=True)
class Unmatched:
    """One recorded topic whose reader has matched fewer publishers than it needs."""

    topic: str
    matched: int
    needed: int

    def __str__(self) -> str:
        return f"{self.topic}: {self.matched} of {self.needed} publishers matched"


def unmatched(topics: Sequence[str], matched: Sequence[int], discovered: Sequence[int],
              expected: Mapping[str, int]) -> list[Unmatched]:
    """The recorded topics not ready yet.

    Parameters
    ----------
    topics : sequence of str, (n,)
        The recorded topics, in the order of ``matched`` and ``discovered``.
    matched : sequence of int, (n,)
        Publishers each topic's reader has matched (the reader's side).
    discovered : sequence of int, (n,)
        Publishers of each topic the recorder's participant has discovered that the reader can
        match (recorded type, compatible QoS).
    expected : mapping of str to int
        Publishers to wait for per topic (``wait_for_publishers``); topics not named: 0.

    Returns
    -------
    list of Unmatched
        Empty when the recorder is ready.
    """
    out = []
    for topic, m, d in zip(topics, matched, discovered, strict=True):
        needed = max(int(expected.get(topic, 0)), int(d))
        if m < needed:
            out.append(Unmatched(topic, int(m), needed))
    return out


def unknown_topics(expected: Mapping[str, int], topics: Sequence[str]) -> list[str]:
    """``wait_for_publishers`` topics the recorder does not record (a configuration error: it
    would wait for them for ever)."""
    return [t for t in expected if t not in topics]


class Readiness:
    """The recorder's readiness, checked until it holds once (then it stays ready).

    Parameters
    ----------
    expected : mapping of str to int
        ``wait_for_publishers``.
    now : float
        Monotonic time at the start, s.
    """

    def __init__(self, expected: Mapping[str, int], now: float):
        self.expected = dict(expected)
        self.start = float(now)
        self.ready_after_s: float | None = None
        self.waiting: list[Unmatched] = []

    @property
    def ready(self) -> bool:
        return self.ready_after_s is not None

    def check(self, now: float, topics: Sequence[str], matched: Sequence[int],
              discovered: Sequence[int]) -> bool:
        """Whether the recorder became ready with these counts (True once, at the transition)."""
        if self.ready:
            return False
        self.waiting = unmatched(topics, matched, discovered, self.expected)
        if self.waiting:
            return False
        self.ready_after_s = float(now) - self.start
        return True
