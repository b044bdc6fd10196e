# Parameters of the gait player node (exo_gait_player `gait_player`).
gait_player:
  ros__parameters:
    use_sim_time: true      # lock-step: the plant's /clock drives the 100 Hz stream
    reference_file: ""      # processed reference (.json from `exo-gait process`); "" = embedded
                            # normative model (not a subject recording)
    speed_m_s: 1.2          # m/s, walking speed of the embedded model (sets its cycle duration)
    cycles: 1               # gait cycles to play
    rate_hz: 100.0          # Hz, desired-trajectory rate (the paper's 0.01 s sampling)
    start_time_s: 0.0       # s, clock time of phase 0 of the first cycle; with use_sim_time
                            # false (real time), 0 = once wait_for_topics hold, + realtime_lead_s
    lookahead_s: 0.02       # s, each sample goes out this long before its stamp (an interpolating
                            # controller needs the sample after a state's time)
    realtime_lead_s: 1.0    # s, real time only: from "every subscriber is there" to phase 0
    wait_for_topics: ["/desired_joint_states=2"]  # start the run once the stream has matched
                            # subscribers: the plant (its time 0 and initial state is the first sample)
                            # and the controller (exo-bringup: 3, with the recorder: no first sample
                            # lost); real time: phase 0 then
                            # + realtime_lead_s; [""] = no wait (no recorder in the graph)
    wait_for_recorder: false  # true: also wait for the recorder's /recorder/ready (its readers matched
                            # every publisher, so no first sample is lost; exo-bringup: true)
    # Real time (issue #20, docs/realtime.md, exo_ros_common.realtime): the process measures; off
    # here, exo-bringup --mode realtime switches them on; outcomes in the player's realtime event.
    rt_measures: false
    rt_affinity: true       # pin the process's threads to rt_cpus; false = no pinning
    rt_cpus: [-1]           # CPU indices into the allowed ones (-1 the last)
    rt_fifo_priority: 40    # SCHED_FIFO priority, 1-99; 0 = ordinary scheduling (40: below the plant's and
                            # the controller's 50, so the 100 Hz stream never delays the 1 kHz loop)
    rt_mlockall: true
    rt_dds_affinity: true   # pin the DDS threads to rt_cpus too, one priority below the loop
                            # (exo-bringup's composed process: false, its loop does not cross DDS)
    rt_cpu_latency: true
    rt_gc: freeze_disable   # freeze_disable | freeze | default
