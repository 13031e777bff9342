"""The loop's topics, live, over the Foxglove WebSocket protocol (``blimp demo --foxglove``).

What foxglove_bridge does for an apt-installed robot, done in the demo's own process with
foxglove-sdk from PyPI (the optional extra ``foxglove``, pinned in requirements-foxglove.txt):
every contract topic (what the recorder records) is subscribed raw, and its CDR bytes are logged
unchanged to an SDK channel of the same name whose schema is the message definition
(``ros2msg``), as foxglove_bridge advertises ROS 2 topics. The Foxglove app decodes them as it
decodes a bag's, so the shipped layout (config/foxglove/blimp_layout.json) shows the same panels
live and recorded.
Log times are the node's clock: sim time in the demo, as in its bag.
"""
from dataclasses import replace

from rclpy.node import Node

from blimp_learning.bag.writer import TYPESTORE
from blimp_learning.contract import CONTRACT, relative, topic_spec
from blimp_learning.ros.recorder_node import message_class, subscription_qos

TOPICS = tuple(relative(name) for name in CONTRACT)   # the recorder's default: every contract topic
DEFAULT_PORT = 8765   # the Foxglove app's default connection, ws://localhost:8765
INSTALL_HINT = ("pip install 'blimp_learning[foxglove]' (or -r requirements-foxglove.txt); "
                'on a robot with apt ROS use foxglove_bridge instead (README)')


class FoxgloveLive(Node):
    """Serves ``topics`` (contract names, relative to the namespace) on a Foxglove WebSocket server.

    ``port`` 0 takes any free port (``self.port`` says which). Raises ImportError with
    INSTALL_HINT when foxglove-sdk is not installed.
    """

    def __init__(self, port: int = DEFAULT_PORT, host: str = '127.0.0.1',
                 topics=TOPICS, **kwargs):
        try:
            import foxglove
        except ImportError as exc:
            raise ImportError(f'foxglove-sdk is not installed: {INSTALL_HINT}') from exc
        super().__init__('blimp_foxglove_live', **kwargs)
        self._context = foxglove.Context()   # its own channels, whatever else the process logs
        self.server = foxglove.start_server(name='blimp_learning', host=host, port=port,
                                            context=self._context)
        self.forwarded = {}
        for spec in (topic_spec(entry) for entry in topics):
            spec = replace(spec, name=self.resolve_topic_name(spec.name))
            schema = foxglove.Schema(name=spec.msgtype, encoding='ros2msg',
                                     data=TYPESTORE.generate_msgdef(spec.msgtype, ros_version=2)[0].encode())
            channel = foxglove.Channel(spec.name, schema=schema, message_encoding='cdr',
                                       context=self._context)
            self.forwarded[spec.name] = 0
            self.create_subscription(message_class(spec.msgtype), spec.name,
                                     lambda data, c=channel, t=spec.name: self._forward(c, t, data),
                                     subscription_qos(spec, 10), raw=True)

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return self.server.port

    def _forward(self, channel, topic: str, data: bytes) -> None:
        self.forwarded[topic] += 1
        channel.log(bytes(data), log_time=self.get_clock().now().nanoseconds)

    def close(self) -> None:
        """Stop the server (clients see the connection close)."""
        self.server.stop()


def attach(graph, port: int) -> FoxgloveLive:
    """A FoxgloveLive on the topics of a ``LockstepGraph``, spun and closed with it (sim time)."""
    from rclpy.parameter import Parameter
    live = FoxgloveLive(port, context=graph.context,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
    graph.executor.add_node(live)
    graph.nodes.append(live)
    return live
