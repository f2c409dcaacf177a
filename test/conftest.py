"""
Shared fixtures: DDS isolation, one rclpy context per test, bounded spinning.

Every test process runs on a ``ROS_DOMAIN_ID`` (0-101) no other test process
on the machine holds, with discovery limited to this machine, set before any
rclpy context exists, so parallel runs never cross-talk.
Nothing here spins without a deadline.
"""

from collections import namedtuple
import fcntl
import os
from pathlib import Path
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'minjerk_ros'

# The limits switched off (the node's defaults are config/minjerk.yaml's 1 m/s, 6 m/s^2).
NO_LIMITS = {'max_velocity': 0.0, 'max_acceleration': 0.0}
# The suite checks behaviour, not timing: its stream nodes run at the normal scheduler
# unless a test asks otherwise. A SCHED_FIFO stream (its DDS threads included) on a
# 2-core machine delays the test's own clients: sim-time ticks waited 100 ms at p90.
NORMAL_SCHEDULER = {'stream_priority': 0}

# A colcon workspace holding this package, built as a user would build it.
Installed = namedtuple('Installed', 'workspace prefix env')


# Locks on the domains in use, held until this process exits (see _claim_domain).
_DOMAIN_LOCKS = []


def _claim_domain():
    """
    Return a ROS domain id (0-101) that no other test process on this machine holds.

    Each is claimed with a non-blocking lock on a file of its own, held until
    this process exits: two suites (or two pytest-xdist workers) never share
    one, and nothing ever waits for a lock. Random first, then upwards.
    """
    first = random.SystemRandom().randint(0, 101)
    for offset in range(102):
        domain = (first + offset) % 102
        handle = open(Path(tempfile.gettempdir()) / f'minjerk-test-domain-{domain}.lock', 'a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _DOMAIN_LOCKS.append(handle)
        return domain
    return first  # (102 test processes at once: share)


def pytest_configure(config):
    # Before collection, hence before any rclpy.init in this process or a child.
    # MINJERK_TEST_DOMAIN_ID, if set, is used as it is.
    chosen = os.environ.get('MINJERK_TEST_DOMAIN_ID') or str(_claim_domain())
    os.environ['ROS_DOMAIN_ID'] = chosen
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.pop('ROS_STATIC_PEERS', None)
    for marker in ('flake8: ament_flake8 check', 'pep257: ament_pep257 check',
                   'linter: a linter check', 'slow: takes more than a few seconds'):
        config.addinivalue_line('markers', marker)


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


def lint_paths():
    """Return what the ament linters check: the package's Python, never .venv or build/."""
    names = ('minjerk_ros', 'test', 'benchmarks', 'setup.py')
    return [str(REPO / name) for name in names if (REPO / name).exists()]


@pytest.fixture
def ros_context():
    """Yield an initialised rclpy Context of its own; always shut down afterwards."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def wait_until(predicate, timeout=15.0, step=0.005):
    """
    Wait (without spinning) until ``predicate()`` or ``timeout`` s; return it.

    The default is long: it costs nothing when the effect comes, and a loaded
    machine (a second suite beside this one) delays callbacks by seconds.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(step)
    return True


class SpinThread:
    """Spin an executor in a background thread; ``stop()`` always returns within seconds."""

    def __init__(self, executor):
        self.executor = executor
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.error = None

    def _run(self):
        try:
            while not self._stop.is_set() and self.executor.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception as error:  # shown by stop(); the test fails there
            self.error = error

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5.0)
        assert not self._thread.is_alive(), 'executor thread did not stop'
        if self.error is not None:
            raise self.error


def call_future(future, timeout=20.0):
    """
    Wait for an rclpy Future completed by a spinning thread; return its result.

    The default is long: a request that plans (a re-plan within the limits
    from a moving state) takes a second or more on a loaded 2-core machine,
    and a late reply is not a lost one; a callback that never answers still
    fails here.
    """
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    assert future.done() or done.wait(timeout), 'no response within timeout'
    return future.result()


@pytest.fixture
def spin_thread():
    """Yield a factory for SpinThreads; stops every started one at teardown."""
    started = []

    def start(executor):
        thread = SpinThread(executor).start()
        started.append(thread)
        return thread

    yield start
    for thread in started:
        thread.stop()


class NodeHarness:
    """
    A MinJerkNode and a client node in one executor spun in a background thread.

    The client talks to the node only through its ROS interface: parameter
    services (AsyncParameterClient), ``~/start`` and ``~/stop`` (Trigger), and
    subscriptions that record every message with its arrival time.
    """

    def __init__(self, context, spin_thread, overrides=None, node_name='minjerk'):
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from minjerk_ros.ros.node import MinJerkNode
        from nav_msgs.msg import Path
        import rclpy
        from minjerk_ros.ros.program import MultiThreadedExecutor
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_srvs.srv import Trigger

        overrides = dict(overrides or {})
        self.node = MinJerkNode(
            node_name=node_name, context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.client = rclpy.create_node(f'{node_name}_test_client', context=context)
        self.velocities = []
        self.poses = []
        self.paths = []
        stamped = self.node.get_parameter('stamped').value
        velocity_subscription = self.client.create_subscription(
            TwistStamped if stamped else Twist, 'reference_velocity',
            lambda msg: self.velocities.append((time.monotonic(), msg)), 100)
        self.client.create_subscription(
            PoseStamped, 'reference_pose', lambda msg: self.poses.append(msg), 100)
        self.client.create_subscription(
            Path, f'{node_name}/path', self.paths.append,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.start_client = self.client.create_client(Trigger, f'{node_name}/start')
        self.stop_client = self.client.create_client(Trigger, f'{node_name}/stop')
        self.parameters = AsyncParameterClient(self.client, node_name)
        self._trigger_type = Trigger
        # The node as main() spins it (its stop and confirmations need threads of
        # their own); the client apart.
        self.node_executor = MultiThreadedExecutor(num_threads=6, context=context)
        self.node_executor.add_node(self.node)
        self.node_thread = spin_thread(self.node_executor)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.client)
        self.thread = spin_thread(self.executor)
        assert self.node.wait_for_stream(30.0), 'the stream node did not come up'
        assert self.start_client.wait_for_service(timeout_sec=20.0)
        assert self.stop_client.wait_for_service(timeout_sec=20.0)
        assert self.parameters.wait_for_services(timeout_sec=20.0)
        # The stream comes from the stream node's process, discovered on its own.
        assert wait_until(lambda: velocity_subscription.get_publisher_count() > 0,
                          timeout=20.0), 'reference_velocity not discovered'
        assert wait_until(lambda: self.velocities or not self.node.get_parameter(
            'publish_when_idle').value or self.node.get_parameter('use_sim_time').value,
            timeout=15.0), 'no reference_velocity received'
        self.round_trips = []

    def trigger(self, which='start', timeout=20.0):
        """Call ``~/start`` or ``~/stop``; return the response (round trip recorded)."""
        client = self.start_client if which == 'start' else self.stop_client
        began = time.perf_counter()
        response = call_future(client.call_async(self._trigger_type.Request()), timeout)
        self.round_trips.append((which, time.perf_counter() - began))
        return response

    def started(self):
        """
        Return the Movement the last ``~/start`` put in force, running or ended since.

        Not ``node.running_motion``, which is None once the movement has ended:
        on a loaded machine a reply can arrive after a 1 s movement is over.
        """
        from minjerk_ros.motion.reference import Movement
        state = self.node._reference.state
        movement = state if isinstance(state, Movement) else state.after
        assert isinstance(movement, Movement), f'no movement started: {state}'
        return movement

    def set_params(self, **values):
        """Set parameters one by one through the service; return the results."""
        from rclpy.parameter import Parameter
        future = self.parameters.set_parameters(
            [Parameter(k, value=v) for k, v in values.items()])
        return call_future(future).results

    def set_params_atomically(self, **values):
        """Set parameters all at once through the service; return the one result."""
        from rclpy.parameter import Parameter
        future = self.parameters.set_parameters_atomically(
            [Parameter(k, value=v) for k, v in values.items()])
        return call_future(future).result

    def messages_after(self, count):
        """Return the velocity messages received after the first ``count``."""
        return [msg for _, msg in self.velocities[count:]]

    def close(self):
        self.thread.stop()
        self.node_thread.stop()
        self.executor.shutdown(timeout_sec=2.0)
        self.node_executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.client.destroy_node()


@pytest.fixture
def harness(ros_context, spin_thread):
    """Yield a factory of NodeHarness taking parameter overrides; always cleaned up."""
    made = []

    def make(code_defaults=False, **overrides):
        # Without limits unless asked (most tests plan freely); ``code_defaults``:
        # the node's own defaults, the limits of config/minjerk.yaml.
        overrides = {**NORMAL_SCHEDULER, **overrides}
        if not code_defaults:
            overrides = {**NO_LIMITS, **overrides}
        made.append(NodeHarness(ros_context, spin_thread, overrides))
        return made[-1]

    yield make
    for item in made:
        try:
            item.close()
        except Exception:  # keep cleaning up; the context is shut down anyway
            pass


@pytest.fixture(scope='session')
def installed(tmp_path_factory):
    """
    Build this package with colcon into a temporary workspace (once per session).

    ``env`` is the environment ``source install/setup.bash`` would give:
    AMENT_PREFIX_PATH and PYTHONPATH lead to the installed package, which is
    what ``ros2 run`` and ``get_package_share_directory`` rely on.
    """
    workspace = tmp_path_factory.mktemp('colcon_ws')
    colcon = shutil.which('colcon') or str(Path(sys.executable).with_name('colcon'))
    command = [colcon, '--log-base', str(workspace / 'log'), 'build', '--paths', str(REPO),
               '--build-base', str(workspace / 'build'),
               '--install-base', str(workspace / 'install')]
    result = subprocess.run(command, cwd=workspace, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, f'colcon build failed:\n{result.stdout}\n{result.stderr}'
    prefix = workspace / 'install' / PACKAGE
    version = f'python{sys.version_info.major}.{sys.version_info.minor}'
    site = prefix / 'lib' / version / 'site-packages'
    env = dict(os.environ)
    for name, path in (('AMENT_PREFIX_PATH', prefix), ('PYTHONPATH', site)):
        env[name] = os.pathsep.join(p for p in (str(path), env.get(name, '')) if p)
    return Installed(workspace, prefix, env)


@pytest.fixture
def node_process(installed, ros_context, spin_thread, tmp_path):
    """Start the installed minjerk_node with ROS args; every one is closed in teardown."""
    from test_node_process import NodeProcess
    made = []

    def start(*ros_args):
        made.append(NodeProcess(installed, ros_context, spin_thread, tmp_path, *ros_args))
        return made[-1]

    yield start
    for item in made:
        item.close()
