"""
container: a component container for the package's nodes, served as rclcpp_components serves.

One process that loads and unloads nodes while it runs, over the services of ROS 2 composition
(composition_interfaces): ``~/_container/load_node``, ``~/_container/unload_node`` and
``~/_container/list_nodes``. ``ros2 component load /furuta_container furuta_ros
furuta_ros::PlantSimulator -p mode:=lockstep`` and launch_ros's ``ComposableNodeContainer``
and ``LoadComposableNodes`` talk to it as they talk to rclcpp's ``component_container``.

A loaded node is the node ``ros2 run`` starts, with the request's parameters (a node refuses
one it does not declare, as on the command line), remappings and name. Each load builds it
anew: nothing of a node unloaded before is left in it. What the process keeps between loads is
the interpreter with its imports and the DDS participant, which has already discovered the
graph's others: a run through loaded nodes starts in milliseconds where a process takes
seconds (tools/graph.py ``GraphSession``).

A node with a loop of its own (the plant, the recorder) runs it on the container's thread,
which spins the container's executor meanwhile, so the services are served while it runs. A
node whose run has ended (the plant after ``duration_s``, a recorder closed on idleness, a
node that refused to run) is closed and unloaded by the container, as its process would have
exited; the container logs ``unloaded <name> (uid <n>): exit <code>`` for every node it
unloads. ``unload_node`` asks the node to stop and answers at once; ``list_nodes`` lists the
node until it has closed.

Parameter ``executor``: the executor of the container and its nodes, ``events`` (the plant's
and the controller's) or ``single`` (the recorder's: it takes its messages itself).
"""

from dataclasses import dataclass
import gc
import importlib
import sys
from typing import Optional

from rclpy.node import Node
from rclpy.parameter import Parameter

from .runtime import make_executor, Parameters, release, run_node, running, startup_error

PACKAGE = 'furuta_ros'
# plugin name -> (module of furuta_ros.nodes, class)
COMPONENTS = {
    f'{PACKAGE}::PlantSimulator': ('plant_simulator', 'PlantSimulator'),
    f'{PACKAGE}::ControllerNode': ('controller', 'ControllerNode'),
    f'{PACKAGE}::DisturbanceInjector': ('disturbance_injector', 'DisturbanceInjector'),
    f'{PACKAGE}::Recorder': ('recorder', 'Recorder'),
    f'{PACKAGE}::ArmReferenceNode': ('arm_reference', 'ArmReferenceNode'),
    f'{PACKAGE}::FakeDevice': ('fake_device', 'FakeDevice'),
    f'{PACKAGE}::Replayer': ('replayer', 'Replayer'),
}
# The executable of each component's node: what tools/graph.py loads for a NodeSpec.
PLUGIN_OF = {module: plugin for plugin, (module, _) in COMPONENTS.items()}


@dataclass
class Loaded:
    """A loaded node, and whether its loop has run and whether it was asked to stop."""

    uid: int
    node: Node
    full_name: str
    driven: bool = False
    unloading: bool = False


def component_class(package: str, plugin: str):
    """Return the node class of ``plugin``; raise ValueError with the known ones if none."""
    if package != PACKAGE:
        raise ValueError(f'package {package!r}: this container loads {PACKAGE} only')
    if plugin not in COMPONENTS:
        raise ValueError(f'unknown plugin {plugin!r}: one of {", ".join(sorted(COMPONENTS))}')
    module, name = COMPONENTS[plugin]
    return getattr(importlib.import_module(f'{__package__}.{module}'), name)


def node_arguments(request) -> list:
    """Return the ``--ros-args`` of a LoadNode request's name, namespace and remappings."""
    args = []
    if request.node_name:
        args += ['-r', f'__node:={request.node_name}']
    if request.node_namespace:
        args += ['-r', f'__ns:={request.node_namespace}']
    for rule in request.remap_rules:
        args += ['-r', rule]
    return ['--ros-args', *args] if args else []


class Container(Node):
    """The component container node (see the module docstring)."""

    def __init__(self, **node_options):
        from composition_interfaces.srv import ListNodes, LoadNode, UnloadNode
        super().__init__('furuta_container', **node_options)
        parameters = Parameters(self)
        parameters.add('executor', 'events', 'events or single: the executor of the '
                       'container and of the nodes it loads')
        self.executor_kind = parameters.values()['executor']
        make_executor(self.executor_kind).shutdown()  # refuses an unknown kind now
        self._loaded = {}
        self._next_uid = 1
        prefix = '~/_container/'
        self.create_service(LoadNode, prefix + 'load_node', self._on_load)
        self.create_service(UnloadNode, prefix + 'unload_node', self._on_unload)
        self.create_service(ListNodes, prefix + 'list_nodes', self._on_list)
        self.executor = None
        self.exit_code = 0

    def _on_load(self, request, response):
        try:
            factory = component_class(request.package_name, request.plugin_name)
            overrides = [Parameter.from_parameter_msg(p) for p in request.parameters]
            node = factory(cli_args=node_arguments(request), use_global_arguments=False,
                           parameter_overrides=overrides)
        except Exception as error:  # noqa: B902 - any refusal goes back to the caller
            line = startup_error(error) or f'{type(error).__name__}: {error}'
            response.success, response.error_message = False, line.replace('\n', ' ')
            self.get_logger().error(f'cannot load {request.plugin_name}: '
                                    f'{response.error_message}')
            gc.collect()  # a node refused mid-build leaves no endpoints on the graph
            return response
        loaded = Loaded(self._next_uid, node, node.get_fully_qualified_name())
        self._next_uid += 1
        self._loaded[loaded.uid] = loaded
        self.executor.add_node(node)
        response.success, response.full_node_name, response.unique_id = (
            True, loaded.full_name, loaded.uid)
        self.get_logger().info(f'loaded {loaded.full_name} (uid {loaded.uid})')
        return response

    def _on_unload(self, request, response):
        loaded = self._loaded.get(request.unique_id)
        if loaded is None:
            response.success = False
            response.error_message = f'no node with unique id {request.unique_id}'
            return response
        loaded.unloading = loaded.node.stop_requested = True
        response.success = True
        return response

    def _on_list(self, _request, response):
        response.unique_ids = list(self._loaded)
        response.full_node_names = [loaded.full_name for loaded in self._loaded.values()]
        return response

    def serve(self, executor):
        """Spin; run each loaded node's loop; close and unload the nodes that ended."""
        self.executor = executor
        while running(self):
            pending = next((loaded for loaded in self._loaded.values()
                            if not loaded.driven and hasattr(loaded.node, 'drive')), None)
            if pending is not None:
                pending.driven = True
                pending.node.drive(executor)  # spins the executor: the services go on
            executor.spin_once(timeout_sec=0.05)
            for loaded in [entry for entry in self._loaded.values() if self._ended(entry)]:
                self._unload(loaded)
        self.close()  # on shutdown: every node closes while the executor is still up

    @staticmethod
    def _ended(loaded):
        finished = getattr(loaded.node, 'finished', None)
        done = finished() if finished is not None else False
        looped_once = loaded.driven and finished is None  # a loop that has no end flag
        return loaded.unloading or done or looped_once

    def _unload(self, loaded: Loaded, code: Optional[int] = None):
        # Released first, as runtime.spin does for a node of its own: its close() is then its
        # last word (the controller's zero command), with no queued callback after it.
        node = loaded.node
        close = getattr(node, 'close', None)
        try:
            if self.executor is not None:
                release(self.executor, node)
            if close is not None:
                close()
        finally:
            code = getattr(node, 'exit_code', 0) if code is None else code
            node.destroy_node()
            del self._loaded[loaded.uid]
            self.get_logger().info(f'unloaded {loaded.full_name} (uid {loaded.uid}): '
                                   f'exit {code}')

    def close(self):
        """Close and unload every node still loaded (the container stops)."""
        for loaded in list(self._loaded.values()):
            loaded.node.stop_requested = True
            self._unload(loaded)

    def drive(self, executor):
        """Serve until shutdown (runtime.spin calls it on the main thread)."""
        self.serve(executor)


def main(args=None):
    """Run the container node."""
    try:
        import composition_interfaces.srv  # noqa: F401
    except ImportError:
        print('[ERROR] container: composition_interfaces is not installed (a ROS 2 install '
              'has it; PyPI does not)', file=sys.stderr, flush=True)
        return 2
    return run_node(Container, args)


if __name__ == '__main__':
    raise SystemExit(main())
