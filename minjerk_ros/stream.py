"""
The reference stream in a process of its own, fed the node's Reference states.

Why a process (BENCHMARKS.md, "Stream timing"): in the node's process the
publishing thread shares the interpreter with request handling; under a
burst of requests it waits for the GIL whenever the OS preempts the request
thread holding it, and loses up to a fifth of its samples at 1 kHz. A child
process has an interpreter of its own.

``StreamProcess`` (the node's side) starts ``python -m minjerk_ros.stream``
with one end of a socket pair, sends it its configuration, and then:

* ``install(state, instant)``: hands over a new immutable Reference state
  (pickled, its evaluation tables built beforehand); the child swaps it in,
  or refuses it when the sample of ``instant`` (the state's first) is
  already taken; the node then plans again for a later instant (the
  Reference measures the round trips and hands states over that much
  ahead);
* ``set_values(values)``: ``publish_when_idle`` and ``frame_id``;
  ``set_sim_time(on)``: ``use_sim_time`` changed on the node;
* ``last_sample_ns()``: the child's last grid instant, from shared memory;
* movement ends come back as ``on_ended(start_ns)`` (the node settles its
  own copy of the state), and what to log about them as ``on_log(severity,
  text)``: the child never logs itself, since rclpy's logger inspects the
  caller's frame and source (its first call took 30 ms of CPU, measured in
  the sample loop: a 15-period gap at 500 Hz);
* ``close(final_zero, ack_timeout)``: the child stops sampling, publishes
  the final zero (waiting up to ``ack_timeout`` for acknowledgements) and
  exits. If the node's process dies, the child sees the socket close and
  does the same.

The child (``main``) runs a hidden node ``_<name>_stream`` in the node's
namespace, with ``use_global_arguments=False``: it publishes on the topic
names the node resolved (remaps applied there) and keeps the node clock's
kind (``use_sim_time``: its own ``/clock`` subscription). It ignores SIGINT
and SIGTERM: the node ends it.

Threads of the child, all short: the sample loop (``_Child.run``, the main
thread), the command reader (``_commands``), an executor thread for the
``/clock`` subscription, and DDS's own. With ``priority`` > 0, once it has
set up at the normal scheduler (its imports and DDS set-up take about half
a second of CPU: at real-time priority that CPU is taken from other
real-time processes, other nodes' streams kept on it lost 130 ms), the
child gives the sample loop ``SCHED_FIFO`` at that priority and every other
thread of the process ``SCHED_FIFO`` one below (``helper_priority``; both 1
for priority 1); threads started afterwards inherit from the thread that
starts them. The loop preempts them when a sample is due: at one priority
on one CPU a thread runs until it blocks, and a plan's install or a burst
of discovery traffic would run before the sample. One of them holding the
interpreter gives it up within the switch interval (``SWITCH_INTERVAL``),
and is never preempted by ordinary processes meanwhile; one holding a DDS
writer's lock runs while the loop waits for it, since nothing of the
process is between the two priorities. All of them sleep between samples.
With ``cpus`` (``stream_cpu_affinity``) the process is kept on those CPUs
the same way. Before its participant exists it sets its environment for DDS
over UDP only (``use_udp``, ``dds_transport``): Fast DDS opening a reader's
shared-memory port can sleep 333 ms holding the writer's lock.
"""

import gc
import mmap
import os
import queue
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import weakref

READY_TIMEOUT = 30.0  # s for the child to start
REPLY_TIMEOUT = 10.0  # s for the child to answer an install; then it is ended (install)
CLOSE_TIMEOUT = 5.0  # s for the child to exit when asked
SIM_CLOCK_POLL = 0.1  # s, longest wait of the stream for a /clock jump
SWITCH_INTERVAL = 0.0002  # s, the child's GIL switch interval (its command thread is short)
_LAST = struct.Struct('q')
NS = 1_000_000_000


class StreamGone(RuntimeError):
    """The publishing process has ended or does not answer: nothing was handed over."""


def _warm(state):
    """Build the evaluation tables of every trajectory in ``state``'s chain (pickled along)."""
    if state is None:
        return
    trajectory = getattr(state, 'trajectory', None)
    if trajectory is not None:
        trajectory.sample(0.0)
    _warm(state.before)
    _warm(getattr(state, 'after', None))


def _each_thread(apply):
    """
    Call ``apply(tid)`` for every thread of this process, also those started meanwhile.

    A thread started during the pass inherits from the thread that starts it,
    which may not have been reached yet: list again until no thread is new.
    """
    done = set()
    while True:
        threads = {int(tid) for tid in os.listdir('/proc/self/task')} - done
        if not threads:
            return
        for tid in sorted(threads):
            try:
                apply(tid)
            except ProcessLookupError:  # the thread has ended
                pass
        done |= threads


def use_fifo(priority, others=None):
    """
    Give this process SCHED_FIFO: the calling thread ``priority``, the others ``others``.

    Return '' or why not. ``others`` (default ``priority``) is for every
    other thread of the process; threads started afterwards inherit the
    policy and priority of the thread that starts them (Linux). ``priority``
    0 keeps the normal scheduler. Called once the process has set up
    (imports, DDS participant), so that its start does not hold a CPU at
    real-time priority for the half second its imports take, away from
    other real-time processes (the streams of other nodes).
    """
    if priority <= 0:
        return 'the normal scheduler (stream_priority 0)'
    caller = threading.get_native_id()
    others = priority if others is None else others
    try:
        _each_thread(lambda tid: os.sched_setscheduler(
            tid, os.SCHED_FIFO, os.sched_param(priority if tid == caller else others)))
    except (AttributeError, OSError) as error:  # no CAP_SYS_NICE / rtprio limit, not Linux
        use_normal()
        return (f'the normal scheduler: SCHED_FIFO priority {priority} was refused '
                f'({type(error).__name__}: {error}); allow it with an rtprio limit '
                f'(/etc/security/limits.conf, ulimit -r) or CAP_SYS_NICE, or set '
                f'stream_priority to 0 to silence this')
    return ''


def use_normal():
    """Put every thread of this process back on the normal scheduler (always allowed)."""
    try:
        _each_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0)))
    except (AttributeError, OSError):  # not Linux
        pass


def use_cpus(cpus):
    """
    Keep every thread of this process on the CPUs ``cpus``; return '' or why not.

    Threads started afterwards inherit the mask (Linux). An empty ``cpus``,
    or one that names a CPU this process may not use, leaves it where it is
    allowed to run (any CPU).
    """
    if not cpus:
        return ''
    allowed = None
    try:
        allowed = os.sched_getaffinity(0)
        missing = sorted(set(cpus) - allowed)
        if missing:
            return (f'any CPU: stream_cpu_affinity {sorted(cpus)} names CPU'
                    f'{"s" if len(missing) > 1 else ""} {missing} that this process may not '
                    f'use (it may use {sorted(allowed)}: online CPUs, its cpuset)')
        _each_thread(lambda tid: os.sched_setaffinity(tid, cpus))
    except (AttributeError, OSError) as error:  # not Linux, or refused
        if allowed is not None:
            _each_thread(lambda tid: os.sched_setaffinity(tid, allowed))
        return (f'any CPU: stream_cpu_affinity {sorted(cpus)} was refused '
                f'({type(error).__name__}: {error})')
    return ''


class StreamProcess:
    """The node's handle on the publishing process."""

    def __init__(self, config, on_ended, on_gone=None, on_log=None):
        from multiprocessing.connection import Connection
        self._on_ended = on_ended
        self._on_gone = on_gone
        self._on_log = on_log
        # The child's last sample instant: 8 bytes of memory shared through a memfd
        # (no name to leak if either process is killed).
        memory = os.memfd_create('minjerk_stream_last')
        os.ftruncate(memory, _LAST.size)
        self._shm = mmap.mmap(memory, _LAST.size)
        _LAST.pack_into(self._shm, 0, -1)
        ours, theirs = socket.socketpair()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        try:
            self._process = subprocess.Popen(
                [sys.executable, '-m', 'minjerk_ros.stream', str(theirs.fileno()), str(memory)],
                pass_fds=(theirs.fileno(), memory), env=env, stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
            os.close(memory)
        self._conn = Connection(ours.detach())
        self._send_lock = threading.Lock()
        self._replies = queue.Queue()
        self._ends = queue.Queue()
        self._closing = False
        try:
            self._conn.send(config)
            if not self._conn.poll(READY_TIMEOUT):
                raise RuntimeError(f'the publishing process did not start within '
                                   f'{READY_TIMEOUT!r} s')
            reply = self._conn.recv()
            if reply[0] != 'ready':
                raise RuntimeError(f'the publishing process failed: {reply[1]}')
        except Exception:
            self._kill()
            raise
        # Never outlive this object (a node not destroyed, an interpreter exiting).
        weakref.finalize(self, _end_process, self._process)
        #: '' if the child runs with SCHED_FIFO at the priority asked, else why not.
        self.scheduling = reply[1]
        #: '' if the child runs on the CPUs asked (or any, none asked), else why not.
        self.placement = reply[2]
        #: The child's DDS transport in words (dds_transport: UDP, not shared memory).
        self.transport = reply[3]
        self._reader = threading.Thread(target=self._read, name='minjerk_stream_reader',
                                        daemon=True)
        self._settler = threading.Thread(target=self._settle, name='minjerk_stream_ends',
                                         daemon=True)
        self._reader.start()
        self._settler.start()

    @property
    def pid(self):
        """Return the publishing process's id."""
        return self._process.pid

    def _read(self):
        try:
            while True:
                message = self._conn.recv()
                if message[0] in ('ended', 'log'):
                    self._ends.put(message)
                else:
                    self._replies.put(message)
        except (EOFError, OSError):
            self._replies.put(('gone',))
            self._ends.put(None)
            if not self._closing and self._on_gone is not None:
                try:
                    status = self._process.wait(timeout=CLOSE_TIMEOUT)
                except subprocess.TimeoutExpired:
                    status = None
                self._on_gone(status)

    def _settle(self):
        # Not in the reader: on_ended takes the Reference's lock, which an install
        # holds while it waits for its reply from the reader.
        while True:
            message = self._ends.get()
            if message is None:
                return
            if message[0] == 'ended':
                self._on_ended(message[1])
            elif self._on_log is not None:
                self._on_log(message[1], message[2])

    def last_sample_ns(self):
        """Return the grid instant of the child's last sample (ns), None before the first."""
        if self._shm.closed:
            return self._final_last
        value = _LAST.unpack_from(self._shm, 0)[0]
        return None if value < 0 else value

    def _send(self, message):
        with self._send_lock:
            self._conn.send(message)

    def install(self, state, instant):
        """Hand ``state`` over; False if the sample at ``instant`` was already taken."""
        _warm(state)
        try:
            self._send(('install', state, instant))
            reply = self._replies.get(timeout=REPLY_TIMEOUT)
        except OSError:  # the socket is closed: the child has gone
            reply = ('gone',)
        except queue.Empty:
            # Whether it took the state is unknown: end it rather than let the node's
            # copy and the stream differ (the node then shuts down: on_gone).
            self._process.kill()
            raise StreamGone(f'the publishing process did not answer within '
                             f'{REPLY_TIMEOUT!r} s and was ended') from None
        if reply[0] != 'installed':
            self._replies.put(reply)  # for every later install too
            raise StreamGone(f'the publishing process has ended (exit status '
                             f'{self._process.poll()!r})')
        return reply[1]

    def set_values(self, values):
        """Send the parameters the stream reads: publish_when_idle, frame_id."""
        self._notify(('values', {'publish_when_idle': values['publish_when_idle'],
                                 'frame_id': values['frame_id']}))

    def set_sim_time(self, on):
        """Switch the stream's clock to /clock (True) or the system clock (False)."""
        self._notify(('sim_time', bool(on)))

    def _notify(self, message):
        try:
            self._send(message)
        except OSError:  # the child has gone: the reader has reported it (on_gone)
            pass

    @property
    def alive(self):
        """Return True while the child runs."""
        return self._process.poll() is None

    def close(self, final_zero=True, ack_timeout=0.0):
        """End the child (idempotent), after its final zero if ``final_zero``."""
        if self._closing:
            return
        self._closing = True
        try:
            self._send(('exit', final_zero, ack_timeout))
            self._process.wait(timeout=CLOSE_TIMEOUT + ack_timeout)
        except (OSError, subprocess.TimeoutExpired):
            pass
        self._kill()

    def _kill(self):
        if self._process.poll() is None:
            self._process.kill()
            self._process.wait(timeout=CLOSE_TIMEOUT)
        try:
            self._conn.close()
        except OSError:
            pass
        self._final_last = self.last_sample_ns()
        try:
            self._shm.close()
        except BufferError:  # a reader still holds it (interpreter exit): it goes with it
            pass


def _end_process(process):
    if process.poll() is None:
        process.kill()
        process.wait(timeout=CLOSE_TIMEOUT)


def main(argv=None):
    """Run the publishing process (started by StreamProcess); return the exit status."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from multiprocessing.connection import Connection
    argv = sys.argv[1:] if argv is None else argv
    conn = Connection(int(argv[0]))
    memory = int(argv[1])
    shm = mmap.mmap(memory, _LAST.size)
    os.close(memory)
    config = conn.recv()
    transport, profile = use_udp()
    try:
        child = _Child(config, conn, shm)
    except Exception as error:  # reported to the node, which fails to start
        conn.send(('failed', f'{type(error).__name__}: {error}'))
        return 1
    finally:
        if profile is not None:  # read when the participant was created
            os.unlink(profile)
    # Set up at the normal scheduler: now every thread, DDS's too, the sample loop
    # (this thread) one priority above the others (the module docstring says why).
    placement = use_cpus(config.get('cpus', ()))
    priority = config.get('priority', 0)
    scheduling = use_fifo(priority, helper_priority(priority))
    return child.run(scheduling, placement, transport)


def helper_priority(priority):
    """Return the SCHED_FIFO priority of the publishing process's threads but its loop."""
    return max(1, priority - 1)


def use_udp():
    """
    Set this process's environment for DDS over UDP only, before its participant.

    Return the transport in words and the XML profiles file written (to be
    removed once the participant exists), or None: ``dds_transport`` says why.
    """
    from minjerk_ros.dds_transport import stream_environment
    updates, profile, how = stream_environment(os.environ)
    os.environ.update(updates)
    if profile is None:
        return how, None
    fd, path = tempfile.mkstemp(prefix='minjerk_stream_', suffix='.xml')
    with os.fdopen(fd, 'w') as out:
        out.write(profile)
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return how, path


class _Child:
    """The publishing side: a hidden node, its Reference, the sample loop."""

    def __init__(self, config, conn, shm):
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from minjerk_ros.reference import Reference
        import rclpy
        from rclpy.clock import JumpThreshold
        from rclpy.context import Context
        from rclpy.duration import Duration
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        self._conn = conn
        self._shm = shm
        self._send_lock = threading.Lock()
        self._values = config['values']
        self._context = Context()
        rclpy.init(args=[], context=self._context,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = Node(
            f'_{config["name"]}_stream', namespace=config['namespace'], context=self._context,
            use_global_arguments=False, start_parameter_services=False, enable_rosout=False,
            parameter_overrides=[Parameter('use_sim_time', value=config['use_sim_time'])])
        self._stamped = config['stamped']
        self._velocity_msg = TwistStamped() if self._stamped else Twist()
        self._zero_type = TwistStamped if self._stamped else Twist
        self._pose_msg = PoseStamped()
        self._pose_msg.pose.orientation.w = 1.0
        self._velocity_pub = self._node.create_publisher(
            TwistStamped if self._stamped else Twist, config['velocity_topic'], 10)
        self._pose_pub = self._node.create_publisher(PoseStamped, config['pose_topic'], 10)
        self._clock = self._node.get_clock()
        self._period_ns = config['period_ns']
        self._reference = Reference(config['position'], self._period_ns,
                                    lambda: self._clock.now().nanoseconds)
        self._announced = self._reference.state
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._exit = (True, 0.0)
        self._jump = self._clock.create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=1),
                          min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=lambda jump: self._wake.set())
        # The /clock subscription (use_sim_time, which may be switched at run time)
        # needs spinning.
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()
        # Started here, before use_fifo, so that it gets the helpers' priority (a
        # thread started by the sample loop would inherit the loop's). The node
        # sends nothing before 'ready'.
        threading.Thread(target=self._commands, daemon=True).start()

    def _spin(self):
        try:
            while not self._stop.is_set() and self._context.ok():
                self._executor.spin_once(timeout_sec=SIM_CLOCK_POLL)
        except Exception:  # shutting down
            pass

    def _send(self, message):
        with self._send_lock:
            self._conn.send(message)

    def _commands(self):
        from rclpy.parameter import Parameter
        try:
            while True:
                message = self._conn.recv()
                if message[0] == 'install':
                    self._send(('installed', self._reference.install(message[1], message[2])))
                    self._wake.set()  # its first instant may come before the one awaited
                elif message[0] == 'values':
                    self._values = message[1]
                elif message[0] == 'sim_time':
                    self._node.set_parameters([Parameter('use_sim_time', value=message[1])])
                    self._wake.set()
                elif message[0] == 'exit':
                    self._exit = (message[1], message[2])
                    break
        except (EOFError, OSError):  # the node's process has gone
            pass
        self._stop.set()
        self._wake.set()

    def run(self, scheduling, placement, transport):
        """Sample and publish until told to exit; then the final zero."""
        # Keep what lives as long as the process out of the collector's full passes,
        # and let the sample loop have the interpreter soon after it wakes.
        gc.freeze()
        sys.setswitchinterval(SWITCH_INTERVAL)
        self._send(('ready', scheduling, placement, transport))
        clock, reference, wake, stop = self._clock, self._reference, self._wake, self._stop
        buffer = self._shm
        try:
            while not stop.is_set():
                wake.clear()
                now_ns = clock.now().nanoseconds
                sim = clock.ros_time_is_active
                if sim and now_ns == 0:  # no /clock yet: no grid, nothing to publish
                    wake.wait(SIM_CLOCK_POLL)
                    continue
                sample = reference.sample(now_ns)
                if sample is not None:
                    # The node knows of the sample (and of an end) before anyone gets it.
                    _LAST.pack_into(buffer, 0, sample.t_ns)
                    if sample.ended is not None:
                        self._send(('ended', sample.ended.start_ns))
                    self._emit(sample, sim)
                    continue
                if sim:
                    wake.wait(SIM_CLOCK_POLL)  # set by the jump callback of every /clock
                else:
                    wake.wait(max(0, reference.next_due_ns() - now_ns) / NS)
        finally:
            self._finish()
        return 0

    def _emit(self, sample, sim):
        from minjerk_ros.reference import fmt, Rest
        state = sample.state
        if isinstance(state, Rest) and sample.ended is None:
            first = state is not self._announced and state.after is not None
            self._announced = state
            if not (first or self._values['publish_when_idle']):
                return
        self._publish(sample.t_ns, sample.velocity, sample.position)
        if sample.ended is None:
            return
        self._announced = state
        trajectory = sample.ended.trajectory
        end_ns = sample.ended.start_ns + int(round(trajectory.duration * NS))
        previous_ns = sample.t_ns - sample.skipped_ns - self._period_ns
        if sample.skipped_ns > 0 and end_ns < sample.t_ns - self._period_ns:
            what = 'the clock jumped forward' if sim else 'the stream resumed late'
            self._send((
                'log', 'warning',
                f'{what} by {(sample.t_ns - previous_ns) / NS!r} s (from '
                f'{previous_ns / NS!r} s to {sample.t_ns / NS!r} s), past the end of the '
                f'movement at {end_ns / NS!r} s: it ends at the goal {fmt(trajectory.goal)} m'))
        else:
            self._send(('log', 'info', f'movement ended at rest at {fmt(trajectory.goal)} m'))

    def _publish(self, t_ns, velocity, position):
        msg = self._velocity_msg
        pose = self._pose_msg
        frame_id = self._values['frame_id']
        sec, nanosec = divmod(t_ns, NS)
        if self._stamped:
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            msg.header.frame_id = frame_id
            linear = msg.twist.linear
        else:
            linear = msg.linear
        linear.x, linear.y, linear.z = velocity
        point = pose.pose.position
        point.x, point.y, point.z = position
        pose.header.stamp.sec, pose.header.stamp.nanosec = sec, nanosec
        pose.header.frame_id = frame_id
        self._velocity_pub.publish(msg)
        self._pose_pub.publish(pose)

    def _finish(self):
        import rclpy
        from rclpy.duration import Duration
        final_zero, ack_timeout = self._exit
        try:
            if final_zero and self._context.ok():
                msg = self._zero_type()
                if self._stamped:
                    msg.header.stamp = self._clock.now().to_msg()
                    msg.header.frame_id = self._values['frame_id']
                self._velocity_pub.publish(msg)
                if ack_timeout > 0.0:
                    self._velocity_pub.wait_for_all_acked(Duration(seconds=ack_timeout))
        finally:
            self._stop.set()
            # The rest (threads joined, DDS torn down, the interpreter's exit: tens of
            # milliseconds of CPU) is not real-time work: at real-time priority it
            # would hold up other streams on this CPU.
            use_normal()
            self._spinner.join(2 * SIM_CLOCK_POLL + 1.0)
            self._executor.shutdown(timeout_sec=1.0)
            self._node.destroy_node()
            rclpy.try_shutdown(context=self._context)
            self._shm.close()


if __name__ == '__main__':
    raise SystemExit(main())
