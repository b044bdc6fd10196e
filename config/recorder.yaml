# Parameters of the recorder node (exo_bag `recorder`).
recorder:
  ros__parameters:
    bag_dir: ""             # "" = bags/rosbag2_<date>-<time>
    flush_period_s: 0.5     # s: after a SIGKILL, everything older than this is on disk
    compression: zstd       # zstd | lz4 | none
    nice: 0                 # niceness added (exo-bringup uses 10 in real time: the control loop
                            # first; in lock-step the plant waits for the recorder anyway)
    progress_every_n: 20    # acknowledge the recorded states to the plant every n (and every 20 ms)
    drain_timeout_s: 1.0    # s: on a stop, longest time spent taking what is still queued
    # Announce on /recorder/ready (latched) once the readers have matched these publishers
    # ("/topic=count") and every matchable one discovered; the plant and the player wait for it
    # with wait_for_recorder: true (exo-bringup passes one per stream). [""] = none expected
    wait_for_publishers: [""]
    topics: ["/clock=rosgraph_msgs/msg/Clock",
             "/joint_states=sensor_msgs/msg/JointState",
             "/desired_joint_states=sensor_msgs/msg/JointState",
             "/exo_controller/commands=sensor_msgs/msg/JointState",
             "/exo_controller/controller_state=trajectory_msgs/msg/JointTrajectory",
             "/exo_controller/law_state=sensor_msgs/msg/JointState",
             "/exo_sim/events=std_msgs/msg/String",
             "/parameter_events=rcl_interfaces/msg/ParameterEvent"]
