# blimp_controller_node for the paper's simulated blimp (config/paper/sim.yaml): dt 0.2 s, its box.
/**/blimp_controller_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    Q: [10.0, 1.0]            # state weights [h, hdot]: 2 values (diagonal) or 4 (row-major)
    R: [10.0]                 # action weight (R 1: 383 of 600 transitions left the box in 120 s, R 10: 205)
    tolerance: [0.25, 0.1]    # |s - s*| under which a* itself is applied [m, m/s]
    x_lo: [-5.0, -1.0, -1.0]  # targets outside [x_lo, x_hi] = [h, hdot, a] are rejected
    x_hi: [5.0, 1.0, 1.0]
    safe_command: 0.0         # published with no, a stale or a rejected model, or a stalled state
    model_timeout: 10.0       # s (node clock): Jacobians older than this are stale
    state_timeout: 1.0        # s (steady clock): no state for this long = stalled stream
    diagnostics_period: 1.0   # s (steady clock)
    source_check_period: 1.0  # wall s between looks at the state's and learner topics' publishers; > 1: safe command; 0: off
    # Targets at speed (|hdot*| > runup.min_speed): first hold a run-up point (h_r, 0) behind h*,
    # then track a path accelerating to hdot* that ends on s*; far outside the box: recover.
    # The box is x_lo/x_hi's [h, hdot] part. See blimp_learning/control/lqr.py.
    dt: 0.2                   # s, state period (run-up acceleration = |B_hdot| / dt / runup.scale)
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
      nominal_authority: 2.0     # hdot change per period at a = 1 (dt*k_T/m_eff = 0.2*10/1)
    mpc:                      # the MPC's other settings: config/controller.yaml's defaults
      motor_lag: 0.0             # s: the paper's simulated blimp has no motor lag (paper preset: tau_m 0)
    integral:                 # integral action on the height error at targets at rest (blimp_learning/control/integral.py)
      gain: 0.0                  # action per m of height error per s; 0: off (the default: the learned model's trim holds the goal)
      limit: 0.5                 # |integral| at most, action units
      min_speed: 0.1             # m/s; faster targets get none (reset)
