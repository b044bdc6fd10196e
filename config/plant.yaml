# Parameters of the plant simulator node (exo_sim `plant_simulator`).
plant_simulator:
  ros__parameters:
    plant_model: rigid      # rigid (the paper's model, one rigid body per segment) | coupled (exo_human:
                            # human leg and exoskeleton joined by visco-elastic cuffs; docs/human_in_the_loop.md)
    human_file: ""          # coupled: the cuff, misalignment, passive-moment, joint-damping and human_effort
                            # parameters, one file per concern: "" = config/human.yaml (units, ranges and
                            # sources in its comments; a value outside its range refuses the start)
    human_step_ratio: 1.0   # coupled: h x max_rate of its RK4 sub-steps, (0, 2.5] (the accuracy/cost table
                            # of docs/human_in_the_loop.md); the pelvis must be held, the actuator ideal
    mode: lockstep          # lockstep (simulated time, deterministic) | realtime (wall clock)
    subject: M01            # the simulated subject: preset (M01 M02 P01 P02 P03) or YAML path
    exoskeleton: true       # add the exoskeleton component masses
    control_rate_hz: 1000.0 # Hz, torque loop; the paper's PD gains need about 1 kHz to be stable
    max_plant_dt: 0.001     # s, largest RK4 sub-step within a control period
    seed: 0                 # initial offsets: trial 0 of the offline runner with this seed
    # initial_offset_deg: [5.0, -5.0, 0.0, 0.0, 0.0, 0.0]   # or explicit, clinical deg
    torque_bandwidth_hz: 0.0  # Hz, actuator: first-order lag of the applied torque; 0 = none (the paper)
    armature_kg_m2: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # kg m^2, motor reflected inertia N^2 J per joint
                            # (l_hip..r_ankle); presets: config/actuators.yaml, exo-bringup --armature NAME
    pelvis: held            # held | prescribed (the reference's pelvis vertical motion)
    duration_s: 0.0         # s, length of the run; 0 = the gait player's cycles (its desired_stream event),
                            # without a desired stream: until stopped
    desired_source: auto    # stream (time 0 = the first /desired_joint_states sample) | reference (no
                            # stream: the embedded model / reference_file from time 0) | auto (stream if
                            # the topic has a publisher once wait_for_topics hold, else reference)
    reference_file: ""      # prescribed pelvis only: the player's reference file ("" = embedded model)
    speed_m_s: 1.2          # m/s, prescribed pelvis only: the embedded model's speed (the player's)
    command_timeout_s: 0.5  # s: lock-step: wall time without the answer to a state, the controller
                            # gone (its liveliness lost), before the safe torque; real time: a stall
                            # this long is announced (command_timeout)
    first_command_timeout_s: 30.0  # s, lock-step: the same for the run's first state (a loaded
                            # machine's slow controller start is not a stall)
    live_command_timeout_s: 30.0   # s, lock-step: the longest wait for the answer of a controller
                            # that is alive (a loaded or paused machine: slower, never different)
    max_command_age_periods: 1  # real time: the oldest command applied, in control periods (an older
                            # one is never held: the safe torque instead); with the guard an upper bound
    command_age_guard: true # real time: lower it to the running law's safe age (stable at every pose
                            # of the workspace, docs/robustness.md): PD / PD+G at 1 kHz: 0 (one period of
                            # delay is unstable with the ankle plantarflexed >= 17 deg), CT: 1
    safe_torque: damping    # zero | damping (tau = -safe_damping * qd, recomputed every period)
    safe_damping: 20.0      # N m s / rad
    controller_name: exo_controller
    # Start only when these topics have this many subscribers. A lone plant: someone listening to
    # the states (your own controller). exo-bringup passes the full graph's counts (controller and
    # recorder up: exo_sim.plant_params.GRAPH_WAIT).
    wait_for_topics: ["/joint_states=1"]
    wait_for_recorder: false  # true: also wait for the recorder's /recorder/ready (its readers matched
                            # every publisher, so no first state or command is lost; exo-bringup: true)
    startup_timeout_s: 60.0 # s
    executor: events        # events (rclpy EventsExecutor) | single
    engine: compiled        # a period's integration: compiled (numba; pelvis held; also the coupled plant's,
                            # exo_human.compiled) | numpy (the reference path)
    clock_period_s: 0.01    # s, lock-step: /clock at multiples of 10 ms = 100 Hz (the player's rate)
    record_window_steps: 200  # lock-step flow control: at most this many states ahead of what the
                            # recorder acknowledged (below the publishers' 1000-message queues: a
                            # slow or paused recorder slows the run, loses nothing); 0 = off
    record_timeout_s: 10.0  # s: a recorder silent this long while the plant waits is given up
    # Real time (mode realtime only; issue #20, docs/realtime.md, exo_ros_common.realtime): the
    # process measures, each with a typed outcome in the started / finished events (applied, off,
    # not_permitted: EPERM for an unprivileged user, one warning line, the run goes on; not_available)
    rt_measures: true       # false: none of the rt_* measures below
    rt_affinity: true       # pin the process's threads to rt_cpus; false = no pinning
    rt_cpus: [-1]           # CPU indices into the allowed ones (-1 the last)
    rt_fifo_priority: 50    # SCHED_FIFO priority of the loop's thread, 1-99 (its DDS threads one below,
                            # pinned with it: rt_dds_affinity); 0 = ordinary scheduling. Not permitted
                            # for an unprivileged user without a limits.conf rtprio grant: one warning
                            # line, the run goes on
    rt_mlockall: true       # lock the process's memory (no page faults in the loop)
    rt_dds_affinity: true   # pin the DDS threads to rt_cpus too, one priority below the loop
                            # (exo-bringup's composed process: false, its loop does not cross DDS)
    rt_cpu_latency: true    # hold /dev/cpu_dma_latency at 0 us: no deep CPU idle (on a VM: no halted vCPU to wake)
    rt_gc: freeze_disable   # garbage collector in the run: freeze_disable | freeze | default
    rt_preallocate: true    # the state's message serialised into a buffer allocated before the loop
    rt_direct: true         # composed with the controller: state -> command by direct call in one callback
