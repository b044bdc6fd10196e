"""The gait player node's parameters (ROS-free: the node, exo-bringup and the launch file read
this one table). Defaults and units as in ``config/gait_player.yaml``."""

from __future__ import annotations

from exo_ros_common.params import NodeParameters, ParamSpec, integer, number, topic_counts, wait_for_recorder_spec
from exo_ros_common.realtime import parameter_specs as realtime_specs



PLAYER = NodeParameters(
    node="gait_player", executable="exo-gait-player", package="exo_gait_player",
    module="exo_gait_player.entry:gait_player", params_file="gait_player.yaml", specs=(
        ParamSpec("reference_file", "", "processed reference (.json from exo-gait); empty = the embedded "
                  "normative model"),
        ParamSpec("speed_m_s", 1.2, "walking speed of the embedded model, m/s (sets its cycle duration)",
                  number(lo=0.1, hi=3.0, unit="m/s")),
        ParamSpec("cycles", 1, "number of gait cycles to play", integer(lo=1, hi=100_000)),
        ParamSpec("rate_hz", 100.0, "desired-trajectory rate, Hz", number(lo=1.0, hi=10_000.0, unit="Hz")),
        ParamSpec("start_time_s", 0.0, "clock time of phase 0 of the first cycle, s; on the wall clock "
                  "(use_sim_time false) 0 means: once wait_for_topics are satisfied, + realtime_lead_s",
                  number(lo=0.0, unit="s")),
        ParamSpec("lookahead_s", 0.02, "publish each sample this long before its stamp, s (an interpolating "
                  "controller needs the sample after a state's time; at least one sample period)",
                  number(lo=0.0, hi=10.0, unit="s")),
        ParamSpec("realtime_lead_s", 1.0, "wall-clock runs: seconds from 'every subscriber is there' to "
                  "phase 0 (time for the plant to start its clock)", number(lo=0.0, hi=600.0, unit="s")),
        ParamSpec("wait_for_topics", ["/desired_joint_states=2"], "topic=count subscriber counts to wait for "
                  "before the run starts (own topics: matched subscriptions), so that the first samples "
                  "reach the plant and the controller (exo-bringup: 3, the recorder too); wall-clock runs: phase 0 = then + realtime_lead_s; [''] = none",
                  topic_counts(allow_empty=True)),
        wait_for_recorder_spec(),
        # real time (issue #20; exo_ros_common.realtime): the desired stream is part of the loop (a
        # late sample stops the controller's answers); off by default, exo-bringup --mode realtime
        # switches it on, below the plant's and the controller's priority
        *realtime_specs(on_by_default=False, fifo_priority=40),
    ))
