# blimp_sim_node, realistic preset: the paper's real blimp (4 samples/s, box h∈[-1,1] m,
# ḣ∈[-0.6,0.6] m/s). SI units. Run: blimp_sim_node --ros-args --params-file config/sim.yaml
/**/blimp_sim_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    preset: realistic         # defaults for the physics below (read-only at run time)
    # heave model (m + m_a) ḧ = L0 + k_T·sat(a) − c1 ḣ − c2 |ḣ| ḣ
    m: 1.135                  # kg, total mass including helium
    m_a: 0.77                 # kg, added mass (m_eff ≈ 1.9 kg)
    L0: 0.02                  # N, net lift at a = 0 (trim)
    k_T: 0.3                  # N, thrust at a = 1
    reverse_thrust_ratio: 1.0 # reverse thrust / forward thrust (0.6 for a typical propeller)
    c1: 0.05                  # N·s/m, linear drag
    c2: 0.51                  # kg/m, quadratic drag (½ ρ C_D A, C_D 0.6)
    tau_m: 0.0                # s, motor lag (0: none; 0.1-0.3 s for a real motor)
    L0_rate: 0.0              # N/s, steady lift drift (helium leak)
    L0_walk: 0.0              # N/√s, random-walk lift drift (temperature)
    dt: 0.25                  # s, period: one state per step
    substeps: 10              # RK4 sub-steps per period
    process_noise_std: [0.002, 0.005]   # [m, m/s] added to each next state
    sensor_noise_std: [0.01, 0.02]      # [m, m/s] on the published state only
    # node
    initial_state: [0.0, 0.0] # [h, ḣ]
    seed: 0                   # -1: fresh entropy each run
    publish_clock: false      # true: the sim owns /clock, the other nodes use_sim_time
    start_time: 0.0           # s, sim time of the first state when publish_clock
    real_time_factor: 1.0     # sim s per wall s; 0 or .inf: as fast as possible
    lockstep: false           # true: step k+1 only after the command answering state k
    lockstep_timeout: 2.0     # wall s to wait for that command; 0: forever
    command_timeout: 1.0      # sim s after which the held command is stale; 0: never
    safe_action: [0.0]        # applied with no command or a stale one
    wait_for_subscribers: 0   # hold the first state until this many state subscribers
    warn_period: 5.0          # wall s between repeated warnings of one kind
    source_check_period: 1.0  # wall s between looks at /blimp/motor_cmd's publishers; > 1: safe action; 0: off
