"""
The node's publishing process (stream.py): its scheduling, its clock, its end.

What the node process and the publishing process each are, is read off
``/proc`` and the scheduler (``os.sched_getscheduler``), not off the node's
own account.
"""

import ast
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from conftest import REPO, wait_until
from minjerk_ros.stream import helper_priority, use_fifo
import pytest
from reliability_support import NS, stamp_ns

pytestmark = pytest.mark.timeout(120)


def _threads(pid):
    return [int(task.name) for task in Path(f'/proc/{pid}/task').iterdir()]


def _children(pid):
    found = []
    for task in Path(f'/proc/{pid}/task').glob('*/children'):
        found += [int(c) for c in task.read_text().split()]
    return found


def _gone(pid):
    """Return True once ``pid`` has exited (no process, or a zombie not yet reaped)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return True
    return state in ('Z', 'X')


# Run in a new interpreter: drop CAP_SYS_NICE (capset) and the rtprio limit, as an
# ordinary user's process has neither, then ask for SCHED_FIFO.
_UNPRIVILEGED = """
import ctypes, resource
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
class Header(ctypes.Structure):
    _fields_ = [('version', ctypes.c_uint32), ('pid', ctypes.c_int)]
class Data(ctypes.Structure):
    _fields_ = [('effective', ctypes.c_uint32), ('permitted', ctypes.c_uint32),
                ('inheritable', ctypes.c_uint32)]
libc = ctypes.CDLL(None, use_errno=True)
header, data = Header(0x20080522, 0), (Data * 2)()
assert libc.capget(ctypes.byref(header), data) == 0, ctypes.get_errno()
CAP_SYS_NICE = 23
data[0].effective &= ~(1 << CAP_SYS_NICE)
data[0].permitted &= ~(1 << CAP_SYS_NICE)
assert libc.capset(ctypes.byref(header), data) == 0, ctypes.get_errno()
"""


def _use_fifo_in_a_child(priority, unprivileged, others=None):
    """
    Run use_fifo(priority, others) in a new interpreter with a thread already running.

    Return (reason, policy, priority) of its main thread, and the same
    (policy, priority) of the thread that ran before and of one started after;
    last, the set of their (policy, priority) after use_normal().
    """
    code = ((_UNPRIVILEGED if unprivileged else '') +
            'import os, threading; from minjerk_ros.stream import use_fifo, use_normal\n'
            'def policy(tid):\n'
            '    return (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)\n'
            'release, ids = threading.Event(), []\n'
            'def wait():\n'
            '    ids.append(threading.get_native_id()); release.wait(30)\n'
            'before = threading.Thread(target=wait); before.start()\n'
            'while not ids: pass\n'
            f'reason = use_fifo({priority}, {others})\n'
            'after = threading.Thread(target=wait); after.start()\n'
            'while len(ids) < 2: pass\n'
            'found = (reason,) + policy(0) + (policy(ids[0]), policy(ids[1]))\n'
            'use_normal()\n'
            'print(repr(found + ({policy(0), policy(ids[0]), policy(ids[1])},)))\n'
            'release.set()\n')
    result = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, timeout=60,
        cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert result.returncode == 0, result.stderr
    return ast.literal_eval(result.stdout.strip())


def test_use_fifo_gives_the_priority_or_says_why_not():
    assert use_fifo(0) == 'the normal scheduler (stream_priority 0)'
    reason, policy, priority, before, after, _ = _use_fifo_in_a_child(12, unprivileged=True)
    assert policy == os.SCHED_OTHER and priority == 0
    assert before == after == (os.SCHED_OTHER, 0)
    assert 'SCHED_FIFO priority 12 was refused (PermissionError' in reason, reason
    assert 'rtprio' in reason and 'stream_priority to 0' in reason
    # With this process's privileges: granted, or refused with the same explanation;
    # for the thread that ran before the call too, and for one started after it
    # (which inherits the caller's). The others at their own priority, if given.
    for others in (None, 7):
        reason, policy, priority, before, after, normal = _use_fifo_in_a_child(
            12, unprivileged=False, others=others)
        # use_normal() (before the publishing process's teardown) puts all of them back.
        assert normal == {(os.SCHED_OTHER, 0)}
        if reason:
            assert 'SCHED_FIFO priority 12 was refused' in reason
            assert (policy, priority) == before == after == (os.SCHED_OTHER, 0)
        else:
            assert (policy, priority) == after == (os.SCHED_FIFO, 12)
            assert before == (os.SCHED_FIFO, 12 if others is None else others)


def test_the_publishing_process_helpers_are_one_priority_below_its_loop():
    assert [helper_priority(p) for p in (1, 2, 50, 99)] == [1, 1, 49, 98]


@pytest.mark.parametrize('priority', [50, 0])
def test_every_thread_of_the_publishing_process_has_the_priority(harness, priority):
    h = harness(stream_priority=priority)
    pid = h.node.stream_pid
    assert pid in _children(os.getpid()) and pid != os.getpid()
    scheduling = h.node.stream_scheduling
    if priority and scheduling:  # this machine refuses SCHED_FIFO: the reason is given
        assert 'was refused' in scheduling
    granted = priority and not scheduling
    threads = _threads(pid)
    assert pid in threads and len(threads) > 3  # the sample loop, its helpers, DDS's
    for tid in threads:
        # The sample loop (the main thread) above every other thread of the process.
        expected = (os.SCHED_OTHER, 0)
        if granted:
            expected = (os.SCHED_FIFO, priority if tid == pid else helper_priority(priority))
        assert (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority) == \
            expected, (tid, Path(f'/proc/{pid}/task/{tid}/comm').read_text())
    # The node's own process (requests, planning) keeps the normal scheduler.
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    # And the stream is that process's: no sample is stamped while it is stopped.
    period = NS // 100
    os.kill(pid, signal.SIGSTOP)
    stopped = time.time_ns()
    try:
        time.sleep(0.3)
    finally:
        resumed = time.time_ns()
        os.kill(pid, signal.SIGCONT)
    assert wait_until(lambda: h.poses and stamp_ns(h.poses[-1]) >= resumed, timeout=10.0)
    stamps = [stamp_ns(pose) for pose in list(h.poses)]
    assert not [t for t in stamps if stopped + 2 * period <= t < resumed - period]


def test_every_thread_of_the_publishing_process_stays_on_the_cpus_asked(harness):
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1]
    h = harness(stream_cpu_affinity=[cpu])
    assert h.node.stream_placement == ''
    pid = h.node.stream_pid
    for tid in _threads(pid):
        assert os.sched_getaffinity(tid) == {cpu}, tid
    # The node's own process is not pinned.
    assert sorted(os.sched_getaffinity(0)) == allowed
    assert wait_until(lambda: len(h.poses) > 5, timeout=10.0), 'no stream from the pinned process'


def test_cpus_the_node_may_not_use_are_named_and_the_stream_runs_on_any(harness):
    allowed = os.sched_getaffinity(0)
    missing = max(allowed) + 1  # beyond every CPU this process may use
    h = harness(stream_cpu_affinity=[min(allowed), missing])
    assert h.node.stream_placement == (
        f'any CPU: stream_cpu_affinity {[min(allowed), missing]} names CPU {[missing]} that '
        f'this process may not use (it may use {sorted(allowed)}: online CPUs, its cpuset)')
    for tid in _threads(h.node.stream_pid):
        assert os.sched_getaffinity(tid) == allowed, tid
    assert wait_until(lambda: len(h.poses) > 5, timeout=10.0), 'no stream'


def _shared_memory_ports(pid):
    """Return the Fast DDS shared-memory ports process ``pid`` has mapped."""
    return {line.split()[-1] for line in Path(f'/proc/{pid}/maps').read_text().splitlines()
            if '/dev/shm/fastrtps_port' in line}


def test_the_publishing_process_sends_over_udp_not_shared_memory(harness):
    # Opening a reader's shared-memory port can hold publish() for 333 ms
    # (dds_transport); the stream reaches this process's subscriptions over UDP.
    h = harness()
    assert wait_until(lambda: len(h.poses) > 5, timeout=10.0), 'no stream'
    # This process keeps rmw_fastrtps's LOCALHOST set-up, shared memory included:
    # what the check looks for is there to be seen.
    assert _shared_memory_ports(os.getpid())
    assert _shared_memory_ports(h.node.stream_pid) == set()
    assert h.node.stream_transport == 'UDP (no shared memory), localhost discovery'


def test_use_sim_time_switched_on_and_off_at_run_time(harness):
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    h = harness(stamped=True)
    publisher = h.client.create_publisher(Clock, '/clock', 10)
    (result,) = h.set_params(use_sim_time=True)
    assert result.successful, result.reason
    # Both processes subscribe to /clock once use_sim_time is on.
    assert wait_until(lambda: publisher.get_subscription_count() >= 2, timeout=10.0)
    sim_ns = 123 * NS + 456

    def sim_sample():
        publisher.publish(Clock(clock=_time_msg(sim_ns)))
        return any(stamp_ns(msg) == sim_ns for _, msg in list(h.velocities))

    assert wait_until(sim_sample, timeout=10.0, step=0.05), 'no sample on the /clock time'
    assert h.node.get_clock().now().nanoseconds == sim_ns
    h.node.set_parameters([Parameter('use_sim_time', value=False)])
    switched = time.time_ns()
    assert wait_until(lambda: stamp_ns(h.velocities[-1][1]) >= switched, timeout=10.0)


def _time_msg(t_ns):
    from builtin_interfaces.msg import Time
    return Time(sec=t_ns // NS, nanosec=t_ns % NS)


def test_the_streams_lines_of_every_severity_are_logged_in_any_order(harness, capfd):
    # rclpy raises ValueError when one call site logs at another severity than the
    # first time: an info movement end, then a warning late resume, once ended the
    # node's thread for the stream's messages (a loaded pair at a43dcae).
    h = harness()
    lines = [('info', 'first info'), ('warning', 'then a warning'), ('info', 'info again'),
             ('error', 'an error'), ('warning', 'a warning again')]
    for severity, text in lines:
        h.node._on_stream_log(severity, text)
    err = capfd.readouterr().err
    for severity, text in lines:
        assert f'[{severity.upper().replace("WARNING", "WARN")}]' in err and text in err, err


def test_the_publishing_process_ends_with_the_node_process(node_process):
    proc = node_process('-p', 'publish_when_idle:=true')
    (child,) = _children(proc.process.pid)
    assert not _gone(child)
    proc.process.kill()  # SIGKILL: the node cannot tell its publishing process anything
    proc.process.wait(timeout=10.0)
    assert wait_until(lambda: _gone(child), timeout=15.0), 'the publishing process lives on'
    count = len(proc.velocities)
    time.sleep(0.5)
    assert len(proc.velocities) <= count + 2, 'reference_velocity still published'


def test_a_node_whose_publishing_process_died_says_so_and_exits(node_process):
    proc = node_process('-p', 'publish_when_idle:=true')
    (child,) = _children(proc.process.pid)
    os.kill(child, signal.SIGKILL)
    status = proc.process.wait(timeout=20.0)
    stderr = proc.stderr()
    assert status == 1, stderr
    assert (f'the publishing process (pid {child}) ended unexpectedly, exit status -9: '
            f'reference_velocity is no longer published; the node shuts down') in stderr
    assert 'Traceback' not in stderr, stderr


def test_requests_after_the_publishing_process_died_are_refused_with_the_reason(harness):
    h = harness()
    pid = h.node.stream_pid
    os.kill(pid, signal.SIGKILL)
    assert wait_until(lambda: not h.node.stream_alive, timeout=20.0)
    for which, done in (('start', 'started'), ('stop', 'stopped')):
        response = h.trigger(which)
        assert not response.success
        assert response.message == (f'not {done}: the publishing process has ended '
                                    f'(exit status -9); restart the node'), response.message
    # A parameter change still succeeds (nothing to tell the stream any more).
    (result,) = h.set_params(frame_id='base_link')
    assert result.successful, result.reason
