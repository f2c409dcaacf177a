"""
The shipped config/minjerk.yaml applies to the node under any name and namespace.

Two instances are started as ``ros2 run`` starts them (the arguments are the
process's global ROS arguments: ``rclpy.init(args=...)``), pushed into
``/left`` and ``/right`` with ``-r __ns:=...``, each in a context of its own;
a client in a third context reads their parameters through the services
``/left/minjerk/get_parameters`` and ``/right/minjerk/get_parameters``.
"""

from conftest import call_future, REPO
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter_client import AsyncParameterClient
import yaml

pytestmark = pytest.mark.timeout(90)

CONFIG = REPO / 'config' / 'minjerk.yaml'


@pytest.fixture
def instances(spin_thread):
    """Yield a factory: start MinJerkNodes from global ROS args; {namespace: client}."""
    from minjerk_ros.ros.node import MinJerkNode
    contexts = []
    nodes = []
    threads = []

    def start(namespaces, params_file, *extra):
        client_context = Context()
        rclpy.init(context=client_context)
        contexts.append(client_context)
        client = rclpy.create_node('namespace_test_client', context=client_context)
        nodes.append(client)
        executor = SingleThreadedExecutor(context=client_context)
        executor.add_node(client)
        clients = {}
        for namespace in namespaces:
            context = Context()
            rclpy.init(args=['minjerk_node', '--ros-args', '-r', f'__ns:={namespace}',
                             '--params-file', str(params_file), *extra], context=context)
            contexts.append(context)
            node = MinJerkNode(context=context)
            nodes.append(node)
            assert node.get_fully_qualified_name() == f'{namespace}/minjerk'
            node_executor = SingleThreadedExecutor(context=context)
            node_executor.add_node(node)
            threads.append(spin_thread(node_executor))
            clients[namespace] = AsyncParameterClient(client, f'{namespace}/minjerk')
        threads.append(spin_thread(executor))
        for namespace, parameters in clients.items():
            assert parameters.wait_for_services(timeout_sec=10.0), namespace
        return clients

    yield start
    for thread in threads:
        thread.stop()
    for node in nodes:
        try:
            node.destroy_node()
        except Exception:  # keep cleaning up; the contexts are shut down anyway
            pass
    for context in contexts:
        rclpy.try_shutdown(context=context)


def _values(parameters, names):
    from rclpy.parameter import parameter_value_to_python
    values = call_future(parameters.get_parameters(names)).values
    return {name: parameter_value_to_python(value) for name, value in zip(names, values)}


def _section(path):
    with open(path) as stream:
        (key, section), = yaml.safe_load(stream).items()
    return key, section['ros__parameters']


@pytest.mark.parametrize('values', ['shipped', 'changed'])
def test_the_shipped_config_reaches_two_namespaced_instances(instances, tmp_path, values):
    key, expected = _section(CONFIG)
    path = CONFIG
    if values == 'changed':
        # The shipped values are mostly the defaults; so that the test can tell "applied"
        # from "ignored", the shipped file's key with every value changed as well.
        expected = dict(expected, goal=[0.25, 0.05], via_points=[0.1, 0.1], duration=2.5,
                        frame_id='arm_base', stop_duration=0.5, rate_hz=250.0,
                        publish_when_idle=False)
        path = tmp_path / 'changed.yaml'
        path.write_text(yaml.dump({key: {'ros__parameters': expected}}))
    clients = instances(['/left', '/right'], path)
    for namespace, parameters in clients.items():
        assert _values(parameters, sorted(expected)) == expected, namespace


def test_a_section_under_the_bare_node_name_misses_a_namespaced_node(instances, tmp_path):
    # Why the shipped file uses /**: `minjerk:` means /minjerk only (rclpy's rule).
    path = tmp_path / 'bare.yaml'
    path.write_text('minjerk:\n  ros__parameters:\n    duration: 2.5\n')
    clients = instances(['/left'], path)
    assert _values(clients['/left'], ['duration']) == {'duration': 1.0}
