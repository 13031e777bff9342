# blimp_controller_node: LQR tracking of the learner's target (SI units).
/**/blimp_controller_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    Q: [10.0, 1.0]            # state weights [h, hdot]: 2 values (diagonal) or 4 (row-major)
    R: [1.0]                  # action weight
    tolerance: [0.05, 0.05]   # |s - s*| under which a* itself is applied [m, m/s]
    x_lo: [-1.0, -0.6, -1.0]  # targets outside [x_lo, x_hi] = [h, hdot, a] are rejected
    x_hi: [1.0, 0.6, 1.0]
    safe_command: 0.0         # published with no, a stale or a rejected model, or a stalled state
    model_timeout: 10.0       # s (node clock): Jacobians older than this are stale
    state_timeout: 1.0        # s (steady clock): no state for this long = stalled stream
    diagnostics_period: 1.0   # s (steady clock)
    source_check_period: 1.0  # wall s between looks at the state's and learner topics' publishers; > 1: safe command; 0: off
    # Targets at speed (|hdot*| > runup.min_speed): first hold a run-up point (h_r, 0) behind h*,
    # then track a path accelerating to hdot* that ends on s*; far outside the box: recover.
    # The box is x_lo/x_hi's [h, hdot] part. See blimp_learning/control/lqr.py.
    dt: 0.25                  # s, state period (run-up acceleration = |B_hdot| / dt / runup.scale)
    runup:
      enabled: true              # false: the plain LQR law for every target
      min_speed: 0.1             # m/s; slower targets are tracked directly
      scale: 1.5                 # full thrust over the design acceleration (drag: ~1.45 to reach 0.56 m/s)
      margin: 0.25               # m, the run-up point may lie this far outside the box
      tolerance: [0.15, 0.1]     # |s - s_r| at which the run-up point counts as reached [m, m/s]
      overshoot: 0.2             # m past h* without reaching: run up again
      recover_margin: [0.5, 0.4] # outside the box by more than this: recover [m, m/s]; h > runup.margin
      recover_inset: 0.2         # m, the recovery hold lies this far inside the box
      hold_limit: 0.3            # |feed-forward| cap at the run-up and recovery holds (near hover)
      nominal_authority: 0.04    # hdot change per period at a = 1 (dt*k_T/m_eff): gain of the holds
    controller: mpc           # mpc: the constrained MPC below (OSQP, blimp_learning/control/mpc.py); lqr: the tracker above
    mpc:                      # Q and R above are its stage weights; the terminal cost is their Riccati solution
      horizon: 40                # steps (10 s at dt 0.25: stop, run up across the room, arrive; 16 steps put off run-ups, 61 % vs 84 % reached)
      R_delta: 0.5               # weight of the command's change per period
      slack_weight: 1000.0       # per m (or m/s) and its square the plan leaves the box [x_lo, x_hi]
      reference: arrival         # targets at speed: arrival (s* at the planned arrival) or every_step
      min_speed: 0.1             # m/s; slower targets are regulated to (Riccati terminal cost)
      arrival_scale: 1.5         # > 1 lengthens the predicted run-up to a target at speed
      arrival_weight: 3.0        # cost of one tolerance of error at the planned arrival
      R_away: 0.025              # R's share on a target at speed's actions other than the arrival's (1: R on every step put run-ups off)
      motor_lag: 0.25            # s, the motor's time constant the plan allows for (0: none); the default, one period, for a motor not measured
      max_iter: 4000             # OSQP: iterations per solve
      time_limit: 0.05           # s per solve; then the last plan's next action, then safe_command
      eps_abs: 0.001
      eps_rel: 0.001
      warm_start: true
    integral:                 # integral action on the height error at targets at rest (blimp_learning/control/integral.py)
      gain: 0.0                  # action per m of height error per s; 0: off (the default: the learned model's trim holds the goal)
      limit: 0.5                 # |integral| at most, action units
      min_speed: 0.1             # m/s; faster targets get none (reset)
