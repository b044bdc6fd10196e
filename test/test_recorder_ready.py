"""The recorder's readiness (exo_bag.ready) on made-up counts: when every publisher it must hear
is matched by its own readers, and not before."""

import pytest

from exo_bag.ready import Readiness, Unmatched, unknown_topics, unmatched

TOPICS = ["/clock", "/commands", "/joint_states"]


def test_expected_publishers_must_be_matched_by_the_reader():
    expected = {"/commands": 1, "/joint_states": 1}
    # the graph shows the controller's publisher, the reader has not matched it: not ready
    assert unmatched(TOPICS, [0, 0, 1], [0, 1, 1], expected) == [Unmatched("/commands", 0, 1)]
    # nothing discovered yet: the expected counts still hold it back
    assert unmatched(TOPICS, [0, 0, 0], [0, 0, 0], expected) == [Unmatched("/commands", 0, 1),
                                                                  Unmatched("/joint_states", 0, 1)]
    assert unmatched(TOPICS, [0, 1, 1], [0, 1, 1], expected) == []


def test_every_discovered_publisher_counts_beyond_the_expected():
    # two publishers of the states discovered (a second plant, a user's node): both must match
    assert unmatched(TOPICS, [0, 1, 1], [0, 1, 2], {"/joint_states": 1}) == [Unmatched("/joint_states", 1, 2)]
    # a topic nobody expected but somebody publishes: waited for too
    assert unmatched(TOPICS, [0, 1, 1], [1, 1, 1], {}) == [Unmatched("/clock", 0, 1)]
    # more matched than discovered (the graph lags the match): ready
    assert unmatched(TOPICS, [1, 1, 2], [0, 1, 1], {"/joint_states": 1}) == []


def test_counts_must_line_up_with_the_topics():
    with pytest.raises(ValueError):
        unmatched(TOPICS, [0, 1], [0, 1, 1], {})


def test_readiness_holds_once_and_stays():
    r = Readiness({"/commands": 1}, now=10.0)
    assert not r.check(10.5, TOPICS, [0, 0, 0], [0, 0, 0])
    assert not r.ready and r.ready_after_s is None
    assert [str(u) for u in r.waiting] == ["/commands: 0 of 1 publishers matched"]
    assert r.check(11.25, TOPICS, [0, 1, 0], [0, 1, 0])       # the transition, once
    assert r.ready and r.ready_after_s == pytest.approx(1.25)
    assert not r.check(12.0, TOPICS, [0, 0, 0], [0, 5, 0])    # once ready, it stays ready
    assert r.ready_after_s == pytest.approx(1.25)


def test_nothing_expected_and_nothing_discovered_is_ready_at_once():
    r = Readiness({}, now=0.0)
    assert r.check(0.0, TOPICS, [0, 0, 0], [0, 0, 0]) and r.ready_after_s == 0.0


def test_expected_topics_that_are_not_recorded_are_named():
    assert unknown_topics({"/commands": 1, "/typo": 2}, TOPICS) == ["/typo"]
    assert unknown_topics({}, TOPICS) == []
