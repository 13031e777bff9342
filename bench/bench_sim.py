"""Simulated seconds per wall second: bare physics, and blimp_sim_node alone as fast as possible.

Run: .venv/bin/python bench/bench_sim.py
"""
import math
import os
import time

import numpy as np

from blimp_sim.dynamics import BlimpHeave, CartPole


def bench_physics(model, steps):
    rng = np.random.default_rng(0)
    s = model.full_state(np.zeros(model.n_observed))
    t0 = time.perf_counter()
    for k in range(steps):
        s = model.step(s, math.sin(0.1 * k), rng=rng)
    wall = time.perf_counter() - t0
    return steps * model.dt / wall, wall / steps


def bench_batch(model, n):
    X = model.box.sample(n, np.random.default_rng(0))
    t0 = time.perf_counter()
    model.transitions(X, rng=np.random.default_rng(1))
    return n / (time.perf_counter() - t0)


def bench_node(sim_seconds, **params):
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from blimp_learning.ros.sim_node import BlimpSimNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=101)
    ex = SingleThreadedExecutor(context=ctx)
    node = BlimpSimNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ex.add_node(node)
    try:
        ex.spin_once(timeout_sec=0.1)
        t_start, w0 = node.sim.t, time.perf_counter()
        while node.sim.t - t_start < sim_seconds:
            ex.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - w0
        return (node.sim.t - t_start) / wall, wall
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main():
    for name, model in (('heave realistic (dt 0.25, 10 RK4 sub-steps)', BlimpHeave.realistic()),
                        ('heave paper + motor lag', BlimpHeave.paper(tau_m=0.2)),
                        ('cart-pole (dt 0.1, 10 sub-steps)', CartPole.paper())):
        rate, per = bench_physics(model, 4000)
        print(f'bare physics, {name}: {rate:,.0f} sim-s per wall-s ({per * 1e6:.0f} µs per step)')
    print(f'batch transitions, heave: {bench_batch(BlimpHeave.paper(), 100_000):,.0f} points per wall-s')
    rate, wall = bench_node(600.0, publish_clock=True, real_time_factor=math.inf)
    print(f'blimp_sim_node alone, publish_clock, as fast as possible: {rate:,.0f} sim-s per wall-s '
          f'(600 sim s in {wall:.2f} wall s)')
    rate, wall = bench_node(600.0, publish_clock=False, real_time_factor=0.0, sensor_noise_std=[0.0, 0.0],
                            process_noise_std=[0.0, 0.0])
    print(f'blimp_sim_node alone, no clock, no noise: {rate:,.0f} sim-s per wall-s')
    rate, wall = bench_node(20.0, publish_clock=True, real_time_factor=10.0)
    print(f'blimp_sim_node at real_time_factor 10: {rate:.2f} sim-s per wall-s (pacing accuracy)')


if __name__ == '__main__':
    main()
