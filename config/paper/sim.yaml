# blimp_sim_node, paper preset: the paper's simulated blimp (section IV-A): F_m = 10 N·a on
# m = 1 kg, δt = 0.2 s (5 samples/s), box h∈[-5,5] m, ḣ∈[-1,1] m/s. The paper states no drag
# or noise figures: drag as the realistic preset, small Gaussian process noise.
# Run: blimp_sim_node --ros-args --params-file config/paper/sim.yaml; the other nodes take the
# files beside this one (same dt and box), and `blimp demo --config-dir config/paper` runs them all.
/**/blimp_sim_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    preset: paper
    m: 1.0
    m_a: 0.0
    L0: 0.0
    k_T: 10.0
    reverse_thrust_ratio: 1.0
    c1: 0.05
    c2: 0.5
    tau_m: 0.0
    L0_rate: 0.0
    L0_walk: 0.0
    dt: 0.2
    substeps: 10
    process_noise_std: [0.01, 0.01]
    sensor_noise_std: [0.0, 0.0]
    initial_state: [0.0, 0.0]
    seed: 0
    publish_clock: true
    start_time: 0.0
    real_time_factor: .inf     # a simulation experiment: as fast as the loop allows
    lockstep: true             # reproducible closed loop
    lockstep_timeout: 2.0
    command_timeout: 1.0
    safe_action: [0.0]
    wait_for_subscribers: 1
    warn_period: 5.0
    source_check_period: 1.0  # wall s between looks at /blimp/motor_cmd's publishers; > 1: safe action; 0: off
