"""The recorder node's parameters (ROS-free: the node, exo-bringup and the launch file read this
one table). Defaults and units as in ``config/recorder.yaml``."""

from __future__ import annotations

from exo_ros_common.topics import DEFAULT_TOPICS
from exo_ros_common.params import NodeParameters, ParamSpec, integer, number, one_of, topic_counts


def _topics_check(v):
    for e in v:
        topic, _, type_name = str(e).partition("=")
        parts = type_name.split("/")
        if not topic.startswith("/") or len(parts) != 3 or parts[1] != "msg" or not all(parts):
            return f"expected entries '/topic=pkg/msg/Type', got {e!r}"
    return None


def _json_object(v):
    import json

    try:
        ok = isinstance(json.loads(v), dict)
    except (TypeError, ValueError):
        ok = False
    return None if ok else f"expected a JSON object, got {v[:80]!r}"


RECORDER = NodeParameters(
    node="recorder", executable="exo-recorder", package="exo_bag", module="exo_bag.entry:recorder",
    params_file="recorder.yaml", specs=(
        ParamSpec("bag_dir", "", "bag directory to create; empty = bags/rosbag2_<date>-<time>"),
        ParamSpec("topics", [f"{t}={ty}" for t, ty in DEFAULT_TOPICS.items()],
                  "topic=pkg/msg/Type entries to record", _topics_check),
        ParamSpec("wait_for_publishers", [""], "/topic=count: publishers the readers must have matched before "
                  "the recorder announces it is ready on /recorder/ready (besides every matchable publisher it "
                  "has discovered); exo-bringup: its graph's streams; [\"\"] = none", topic_counts(allow_empty=True)),
        ParamSpec("settings_json", "{}", "run settings to store in the bag (a JSON object)", _json_object),
        ParamSpec("flush_period_s", 0.5, "longest time a received message stays only in memory, s",
                  number(lo=0.01, hi=60.0, unit="s")),
        ParamSpec("compression", "zstd", "zstd | lz4 | none", one_of("zstd", "lz4", "none")),
        ParamSpec("nice", 0, "scheduling niceness added to this process (real time: 10 keeps the control "
                  "loop first; lock-step: 0, the plant waits for the recorder anyway)", integer(lo=0, hi=19)),
        ParamSpec("progress_every_n", 20, "acknowledge the recorded states to the plant every n states "
                  "(and at least every 20 ms of wall time)", integer(lo=1, hi=1000)),
        ParamSpec("drain_timeout_s", 1.0, "on a stop: longest time spent taking what is still queued, s",
                  number(lo=0.0, hi=30.0, unit="s")),
    ))
