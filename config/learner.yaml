# blimp_learner_node: online MOGP learning with information-gain targets (SI units).
# Box defaults: the paper's real blimp, h in [-1, 1] m, hdot in [-0.6, 0.6] m/s, a in [-1, 1].
/**/blimp_learner_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    dt: 0.25                     # s, state period of the sim or driver
    dt_tolerance: 0.2            # a state pair whose period is off by more than 20 % is rejected
    x_lo: [-1.0, -0.6, -1.0]     # state-action box [h, hdot, a]: candidates and accepted data
    x_hi: [1.0, 0.6, 1.0]
    n_actions: 1
    retrain_period: 2.5          # s (node clock: sim time with use_sim_time)
    inline_cycle: false          # true: run the cycle in the timer callback (lockstep, tests)
    rule: paper                  # best online (docs/results/online); also default (= alc, the offline default), mi, joint, random, grid, flight
    targets_per_cycle: 1         # targets asked per round (the paper rule asks one per output)
    n_candidates: 1000           # uniform candidates scored per selection (MI: ~100 ms at 100 points)
    n_initial: 4                 # points before the first GP fit (random targets, prior model)
    refit_every: 8               # hyperparameter refit every k admissions to the active set (paper: 4), warm-started
    full_fit_growth: 2.0         # ...with seeded restarts when the set doubled since the last one
    gain_threshold: 0.0          # stop asking for targets below this best gain (0: never)
    reach_tolerance: 0.1         # a transition within 10 % of each box side reached the target
    target_timeout: 15.0         # s; then the closest transition seen is taken instead
    max_active: 200              # active-set cap (hyperparameter data, inducing inputs); a newcomer then replaces the most redundant member
    buffer_size: 20000           # transitions kept (a ring buffer: the oldest go first)
    data: all                    # all: every accepted transition informs the posterior; active: the active set alone
    window: 2400                 # transitions in the posterior (the newest, 10 min at 4 Hz); older ones are forgotten
    exact_max: 300               # exact conditioning up to this many transitions, the sparse posterior beyond
    n_inducing: 64               # its inducing inputs, spread over the active set (64: within 0.01 % of exact, bench_loop)
    coverage_per_cycle: 2        # new transitions admitted to the active set per cycle, farthest from it first
    guard: true                  # per output, use the GP's residual (its own or the actuator-matched one) only as far as cross-validation bears it out
    guard_z: 1.0                 # ...its weight: the slope of observed on held-out GP residual minus this many standard errors
    change_threshold: 6.0        # change detector: CUSUM threshold in block standard deviations (0: off; docs/results/settings/change_detector)
    model_output: residual       # residual (s', the GP on the residual of the model below), delta (s' − s) or next (s')
    previous_action: false       # true: the previous period's command is a model input too, x = [h, hdot, a_prev, a] (motor lag; fixed at start-up)
    viable_targets: true       # only targets the blimp can reach and stop from inside the box (online/viable.py)
    learning: true               # false: publish the nominal model only, no fit (the baseline a practitioner flies without learning)
    goal_timeout: 300.0          # s: a goal on blimp/goal ends this long after its newest message (0: never); NaN on the topic cancels
    prior_A: [1.0, 0.25, 0.0, 1.0]   # nominal discrete model s' = A0 s + B0 a (row-major)
    prior_B: [0.0049, 0.04]          # zero-order hold of k_T / m_eff = 0.3 / 1.9: [dt²/2, dt] times it
    noise_floor: 0.01            # lower bound of the fitted noise std: the sensor's noise
    length_floor: 0.3            # GP length scales >= 0.3 x each box side (docs/results/online); 0: none
    action_length_ceiling: 1.0   # GP length scales of the action inputs <= 1 x the action range: reverse thrust is not forward thrust (docs/architecture.md §5); 0: none
    amplitude_floor: 0.4         # each output's own GP amplitude >= 0.4 x its residual's std: never certain where it has not flown (docs/architecture.md); 0: none
    restarts: 2                  # seeded optimiser restarts besides warm, default and nested
    seed: 0
    model_path: ''               # learner state (.npz) written here on shutdown and every save_period
    save_period: 60.0            # s (wall)
    load_path: ''                # resume from a saved learner state
    source_check_period: 1.0     # wall s between looks at the state's and command's publishers; > 1: pair nothing; 0: off
    model_map: true              # publish blimp/learner/model_map (rgb8) after each cycle: ḣ's posterior std over the (h, hdot) box at the target's action (README; 3-9 ms per cycle, bench/bench_model_map.py)
    model_map_size: 128          # its pixels per side of the box (the image is 128 x 140: the colour bar is 12 wide)
