"""The demo's graph: sim, learner, controller (and recorder) in one process, lockstep on sim time.

All four real nodes on one executor, the sim in lockstep publishing /clock as fast as the loop
answers, the others on sim time with the learner's cycle inline and the MPC's OSQP time limit
lifted (``mpc_params.SIM_TIME_LIMIT``): a run is reproducible from its seed. `blimp demo` and
`blimp experiment online` fly through it.

The executor is rclpy's EventsExecutor (``executor='events'``, the default): the same targets
bit for bit as the SingleThreadedExecutor's (test_closed_loop) and faster (bench/bench_demo.py).
It runs the recorder's callbacks in arrival order, /clock t before the state stamped t, where the
SingleThreadedExecutor happened to run the state first; the recorder now writes /clock after the
other messages of its instant (``RecorderNode._on_message``), so that a bag recorded on either
replays with the learner's transitions per cycle (test_replay_learner; before, 9 against 10 in
the first cycle). The MultiThreadedExecutor was 1.5x slower than the single-threaded one and not
reproducible.
"""
from pathlib import Path

EXECUTORS = ('events', 'single')   # LockstepGraph's choices; the first is the default


def build_graph(context, config_dir: Path, bag_dir, seed: int, rule=None, overridden: list = None):
    """The four nodes of the demo, configured from ``config_dir`` for a lockstep sim-time run.

    ``overridden``, when given, receives one line per YAML value the run replaces.
    """
    from rclpy.parameter import Parameter

    from blimp_learning.control.mpc_params import SIM_TIME_LIMIT
    from blimp_learning.params.nodes import loop_warnings
    from blimp_learning.ros.controller_node import ControllerNode
    from blimp_learning.ros.learner_node import LearnerNode
    from blimp_learning.ros.sim_node import BlimpSimNode, parameter_overrides_from_yaml

    def params(name, file, **extra):
        base = parameter_overrides_from_yaml(str(config_dir / file), name)
        for p in base:
            if p.name in extra and p.value != extra[p.name] and overridden is not None:
                overridden.append(f'{file} {p.name}: {p.value!r} -> {extra[p.name]!r}')
        return [p for p in base if p.name not in extra] + [Parameter(k, value=v) for k, v in extra.items()]

    sim_time = {'use_sim_time': True}
    sim = BlimpSimNode(context=context, parameter_overrides=params(
        'blimp_sim_node', 'sim.yaml', publish_clock=True, lockstep=True, lockstep_timeout=0.0,
        real_time_factor=0.0, seed=seed, wait_for_subscribers=2))
    learner_extra = dict(sim_time, inline_cycle=True, seed=seed)
    if rule is not None:
        learner_extra['rule'] = rule
    learner = LearnerNode(context=context, parameter_overrides=params(
        'blimp_learner_node', 'learner.yaml', **learner_extra))
    # In lockstep a wall-clock pause is the learner's inline fit, not a stalled sim: no watchdog.
    controller = ControllerNode(context=context, parameter_overrides=params(
        'blimp_controller_node', 'controller.yaml', state_timeout=1e9, **sim_time,
        **{'mpc.time_limit': SIM_TIME_LIMIT}))
    for message in loop_warnings(learner.config, controller.config):   # files known only together
        controller.get_logger().warning(message)
    nodes = [sim, learner, controller]
    if bag_dir is not None:
        from blimp_learning.ros.recorder_node import RecorderNode
        nodes.append(RecorderNode(context=context, parameter_overrides=params(
            'blimp_recorder_node', 'recorder.yaml', output_dir=str(bag_dir), **sim_time)))
    return nodes


def make_executor(context, kind: str = EXECUTORS[0]):
    """The EventsExecutor (``kind`` 'events', where rclpy has it) or a SingleThreadedExecutor."""
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:   # rclpy before the EventsExecutor: the same order, slower
            pass
        else:
            return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


class LockstepGraph:
    """The graph of ``build_graph`` in its own Context and executor; ``close()`` tears it down.

    ``nodes`` = [sim, learner, controller] (+ recorder with a ``bag_dir``). Raises what
    ``build_graph`` raises (ConfigError, ModelError, ValueError, OSError, BagWriteError), with
    the context already shut down.
    """

    def __init__(self, config_dir: Path, bag_dir, seed: int, rule=None, overridden: list = None,
                 executor: str = EXECUTORS[0]):
        import rclpy
        from rclpy.context import Context

        from blimp_learning.control.lqr import python_control

        if executor not in EXECUTORS:
            raise ValueError(f'executor: one of {EXECUTORS}, got {executor!r}')
        # The controller's first law needs it: imported before the flight, not inside it.
        python_control()
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = make_executor(self.context, executor)
        self.nodes = []
        try:
            self.nodes = build_graph(self.context, config_dir, bag_dir, seed, rule, overridden)
        except BaseException:
            self.close()
            raise
        for node in self.nodes:
            self.executor.add_node(node)
        self.sim, self.learner, self.controller = self.nodes[:3]
        self.recorder = self.nodes[3] if len(self.nodes) > 3 else None

    def spin_once(self, timeout_sec: float = 0.05) -> None:
        """Run at most one ready callback."""
        self.executor.spin_once(timeout_sec=timeout_sec)

    def ok(self) -> bool:
        """Whether the graph's context is still up."""
        import rclpy
        return rclpy.ok(context=self.context)

    def close(self) -> None:
        """Shut the executor down, close and destroy the nodes, shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> 'LockstepGraph':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
