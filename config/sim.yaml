# blimp_sim_node, realistic preset: the paper's real blimp (4 samples/s, box h∈[-1,1] m,
# ḣ∈[-0.6,0.6] m/s). SI units. Run: blimp_sim_node --ros-args --params-file config/sim.yaml
/**/blimp_sim_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    preset: realistic         # defaults for the physics below (read-only at run time)
    # heave model (m + m_a) ḧ = L0 + T − c1 ḣ − c2 |ḣ| ḣ,  τ_m Ṫ = k_T·sat(a) − T
    # (reverse: k_T·ratio·sat(a)); every value's source or estimate: docs/sim_preset.md
    m: 1.135                  # kg, total mass including helium
    m_a: 0.77                 # kg, added mass (m_eff ≈ 1.9 kg)
    L0: 0.02                  # N, net lift at a = 0 at the start (trim)
    k_T: 0.3                  # N, thrust at a = 1
    reverse_thrust_ratio: 0.6 # reverse / forward thrust at equal |a|: a cambered fixed-pitch propeller (1.0: symmetric)
    c1: 0.05                  # N·s/m, linear drag
    c2: 0.51                  # kg/m, quadratic drag (½ ρ C_D A, C_D 0.6)
    tau_m: 0.1                # s, motor+propeller thrust time constant (0: no lag; >= dt/substeps/2)
    L0_rate: -3.8e-6          # N/s, steady lift loss: helium permeating a polyurethane envelope (-0.33 N/day)
    L0_walk: 3.2e-4           # N/√s, lift random walk: air temperature on a taut envelope (0.5 K per √h × 0.038 N/K)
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
