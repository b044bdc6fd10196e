# Parameters of the controller node (exo_control `exo_controller`), also the default gains of the
# offline experiment runner. ROS 2 parameter-file layout: pass with --params-file.
exo_controller:
  ros__parameters:
    # Control law: pd | pd_g | ct (PD, PD + gravity compensation, computed torque; spec sec. 4),
    # or beyond the paper (issue #22): adaptive (Slotine-Li adaptive computed torque) | sliding_mode
    # (computed torque on the nominal model + a boundary-layer sliding term); docs/adaptive.md.
    # Changeable at run time (ros2 param set /exo_controller controller pd_g). A law's state starts
    # from its initial state at the node's start, at every switch to it and at every change of kp,
    # kd or torque_limit: the adaptive estimate theta_hat = the controller's model below (never
    # carried over from an earlier stretch of the law). The estimate is published on
    # /<controller_name>/law_state (sensor_msgs/JointState: name = l_D11 .. r_J_ankle, position =
    # values in kg m^2 (D, J) and kg m (E)), with every state_every_n-th state and at each start.
    controller: ct
    # Actuated joints, in the order of the command's names: /<controller_name>/commands is a
    # sensor_msgs/JointState with these names and one torque per name in effort, N m.
    joints: [l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle]
    # Gains of the paper's Table 2, as printed, the same for both sides. The paper says they
    # satisfy Kd = 2 sqrt(Kp) (critically damped CT error dynamics e'' + Kd e' + Kp e = 0), but
    # that holds at the hip only: damping ratio 1 (hip), 0.866 (knee), 0.707 (ankle).
    kp: [400.0, 300.0, 200.0, 400.0, 300.0, 200.0]    # N m / rad
    kd: [40.0, 30.0, 20.0, 40.0, 30.0, 20.0]          # N m s / rad
    # Per-joint torque saturation, N m; 0 = no limit (the paper's laws are unsaturated).
    torque_limit: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # The new laws' gains follow from kp and kd by rule (docs/adaptive.md): Lambda = kp / kd
    # (10 1/s at every joint), K_D = kd. Their own settings (also read by exo-experiment --gains):
    # adaptive: Gamma gives every parameter alone this adaptation time constant, in cycles of the
    # nominal gait (the embedded default at 1.2 m/s, 1.05 s per cycle)
    adaptive_time_constant_cycles: 1.0            # cycles
    adaptive_armature_max_kg_m2: [0.2, 0.2, 0.2]  # kg m^2, hip, knee, ankle: the estimate's upper bound
    # sliding_mode: the mismatch its gain K = |Y| Dtheta covers (every mass, length and inertia
    # factor within +/- this) and the unknown armature it covers
    sliding_mode_mismatch_percent: 30.0           # %
    sliding_mode_armature_bound_kg_m2: [0.1, 0.1, 0.1]  # kg m^2, hip, knee, ankle
    # The controller's own model (may differ from the plant's to study model mismatch):
    subject: M01          # preset name or subject YAML path
    pelvis: held          # held | prescribed: compensate the reference's pelvis motion (CT)
    # How the 100 Hz desired stream is evaluated at each state's time: hermite (cubic Hermite
    # between the samples; default) | fd (finite differences of the positions) | exact | hold
    # (the analytic reference of reference_file / speed_m_s, phase 0 at the stream's first sample)
    reference_mode: hermite
    stream_timeout_s: 0.05  # s: the stream late (real time): the newest sample held this long, then no command
    reference_file: ""      # exact / hold / prescribed pelvis: the player's reference file ("" = embedded)
    speed_m_s: 1.2          # m/s, exact / hold / prescribed pelvis: the embedded model's speed
    # controller_state (reference, feedback, error, output) for every n-th state: 10 = 100 Hz at
    # the 1 kHz loop, enough for live plots; 1 = every state (costs a DDS message per step)
    state_every_n: 10
    # answer states once the commands have this many matched subscriptions (exo-bringup: 2,
    # the plant and the recorder: no command published before the recorder hears it); a start gate (once open, it stays open); 0 = no wait
    wait_command_subscribers: 0
    exoskeleton: true     # add the exoskeleton component masses
    # Disturbances (issue #12), as the offline runner's options: an actuator delay of N control
    # periods (zero torque before the first command), Gaussian sensor noise on what the law sees
    # (the offline trial noise_trial's numbers with this seed); saturation is torque_limit above.
    delay_periods: 0
    position_noise_sd_rad: 0.0    # rad
    velocity_noise_sd_rad_s: 0.0  # rad/s
    noise_seed: 0
    noise_trial: 0
    # The rate the law sees estimated from the (noisy) angles instead of the measured rate: backward
    # difference over one control period (1 / control_rate_hz, the plant's), then a first-order
    # low-pass (0 = none); the offline runner's --velocity-estimate.
    # Model mismatch (exo_control.mismatch, as exo-experiment's --controller-* options): the
    # controller's model from wrong parameters (the thigh, shank, foot factors on both sides; the
    # random draw is the offline trial noise_trial's).
    controller_mass_error: 0.0
    controller_mass_scale: [1.0, 1.0, 1.0]
    controller_length_scale: [1.0, 1.0, 1.0]
    controller_inertia_scale: [1.0, 1.0, 1.0]
    controller_random_mismatch_percent: 0.0   # %
    controller_mismatch_seed: 0
    velocity_estimate: false
    velocity_estimate_cutoff_hz: 0.0  # Hz
    control_rate_hz: 1000.0           # Hz
    controller_name: exo_controller  # topic prefix: /<controller_name>/commands, /controller_state
    # Real time (issue #20, docs/realtime.md, exo_ros_common.realtime): the process measures; the
    # controller does not know the loop's mode, so off here; exo-bringup --mode realtime switches
    # rt_measures on. Outcomes in the controller's realtime event (applied | off | not_permitted |
    # not_available).
    rt_measures: false
    rt_affinity: true       # pin the process's threads to rt_cpus; false = no pinning
    rt_cpus: [-1]           # CPU indices into the allowed ones (-1 the last)
    rt_fifo_priority: 50    # SCHED_FIFO priority, 1-99 (DDS threads one below); 0 = ordinary scheduling
    rt_mlockall: true
    rt_dds_affinity: true   # pin the DDS threads to rt_cpus too, one priority below the loop
                            # (exo-bringup's composed process: false, its loop does not cross DDS)
    rt_cpu_latency: true
    rt_gc: freeze_disable   # freeze_disable | freeze | default
    rt_preallocate: true    # the command's parts and bytes and the controller state's bytes in buffers allocated before the loop
