# blimp_learner_node for the paper's simulated blimp (config/paper/sim.yaml): dt 0.2 s, box
# h in [-5, 5] m, hdot in [-1, 1] m/s, a in [-1, 1]. SI units.
/**/blimp_learner_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    dt: 0.2                      # s, the paper sim's period (config/paper/sim.yaml)
    dt_tolerance: 0.2            # a state pair whose period is off by more than 20 % is rejected
    x_lo: [-5.0, -1.0, -1.0]     # the paper's simulation box [h, hdot, a]
    x_hi: [5.0, 1.0, 1.0]
    n_actions: 1
    retrain_period: 2.5          # s (node clock: sim time with use_sim_time)
    inline_cycle: false          # true: run the cycle in the timer callback (lockstep, tests)
    rule: paper                  # best online (docs/results/online); also default (= alc, the offline default), mi, joint, random, grid, flight
    targets_per_cycle: 1         # targets asked per round (the paper rule asks one per output)
    n_candidates: 1000           # uniform candidates scored per selection (MI: ~100 ms at 100 points)
    n_initial: 4                 # points before the first GP fit (random targets, prior model)
    refit_every: 4               # hyperparameter refit every k new points (paper: 4), warm-started
    full_fit_growth: 2.0         # ...with seeded restarts when the set doubled since the last one
    gain_threshold: 0.0          # stop asking for targets below this best gain (0: never)
    reach_tolerance: 0.1         # a transition within 10 % of each box side reached the target
    target_timeout: 15.0         # s; then the closest transition seen is taken instead
    max_active: 200              # active-set cap: at it the learner stops asking for targets
    buffer_size: 20000           # transitions kept (a ring buffer: the oldest go first)
    model_output: residual       # residual (s', the GP on the residual of the model below), delta (s' − s) or next (s')
    prior_A: [1.0, 0.2, 0.0, 1.0]    # nominal discrete model s' = A0 s + B0 a (row-major), dt 0.2
    prior_B: [0.2, 2.0]              # zero-order hold of k_T / m = 10 / 1: [dt²/2, dt] times it
    noise_floor: 0.01            # lower bound of the fitted noise std: the sensor's noise
    length_floor: 0.3            # GP length scales >= 0.3 x each box side (docs/results/online); 0: none
    restarts: 2                  # seeded optimiser restarts besides warm, default and nested
    seed: 0
    model_path: ''               # learner state (.npz) written here on shutdown and every save_period
    save_period: 60.0            # s (wall)
    load_path: ''                # resume from a saved learner state
    source_check_period: 1.0     # wall s between looks at the state's and command's publishers; > 1: pair nothing; 0: off
    viable_targets: false       # the paper asks for any state-action of the box (no walls)
    learning: true               # false: publish the nominal model only, no fit (the baseline a practitioner flies without learning)
    goal_timeout: 300.0          # s: a goal on blimp/goal ends this long after its newest message (0: never); NaN on the topic cancels
