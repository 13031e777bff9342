# blimp_controller_node: LQR tracking of the learner's target (SI units).
blimp_controller_node:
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
