"""
The one ``main()`` of the package's ROS programs: a node run until a signal.

rclpy's own signal handlers shut the context down inside the handler, before
a node could send its last messages (the planner ends its stream process,
which publishes a final zero; the recorder finishes its rows). ``run_node``
installs handlers for SIGINT, SIGTERM and SIGHUP that only set a flag,
initialises rclpy without its handlers, builds the node, spins an executor
until the flag is set (or runs the program's own loop), then cleans up in
order: the program's last words, the executor, the node, the context, the
previous signal handlers. A start-up error is one line and exit status 1.
"""

import signal
import sys
import threading
import time

import rclpy
from rclpy import executors
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

__all__ = ['MultiThreadedExecutor', 'SIGNALS', 'one_line', 'run_node', 'spin_until']

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def one_line(error):
    """Return an exception's message on one line (its type's name if it has none)."""
    return ' '.join(str(error).split()) or type(error).__name__


class MultiThreadedExecutor(executors.MultiThreadedExecutor):
    """
    rclpy's MultiThreadedExecutor, without its busy loop while a callback waits for a thread.

    Works around ros2/rclpy#1452 (fixed upstream by ros2/rclpy#1547, not in Jazzy's
    rclpy 7.1.6): a callback submitted to the thread pool but not started yet is yielded
    again at once, so the spinning thread loops, holding the GIL, and the pool's threads
    start late (sim-time ticks of the tests waited 100 ms and more). Here a task waiting
    in the pool is not submitted again, and the spinning thread waits (up to
    ``START_WAIT`` s) for it to start. A coroutine callback suspended after a first run is
    resubmitted as upstream does.
    """

    START_WAIT = 0.05  # s
    _POLL = 0.0001  # s

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._queued = set()  # tasks in the pool, not started yet
        self._queued_lock = threading.Lock()

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False):
        try:
            handler, _, _ = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
        except (ExternalShutdownException, executors.ShutdownException,
                executors.TimeoutException, executors.ConditionReachedException):
            return
        with self._queued_lock:
            queued = handler in self._queued
            if not queued:
                self._queued.add(handler)
        if not queued:
            self._executor.submit(self._run, handler)
            self._futures.append(handler)
        deadline = time.monotonic() + self.START_WAIT
        while handler in self._queued and time.monotonic() < deadline:
            time.sleep(self._POLL)
        for future in self._futures[:]:
            if future.done():
                self._futures.remove(future)
                future.result()  # raise any exceptions

    def _run(self, handler):
        with self._queued_lock:
            self._queued.discard(handler)
        handler()


def spin_until(executor, stop, alive=None, timeout_sec=0.1):
    """Spin ``executor`` until ``stop`` is set, its context ends or ``alive()`` is False."""
    context = executor.context
    while not stop.is_set() and context.ok() and (alive is None or alive()):
        executor.spin_once(timeout_sec=timeout_sec)


def run_node(name, make_node, *, args=None, executor=SingleThreadedExecutor, body=None,
             errors=(ValueError,), on_error=None, last_words=None, shutdown_timeout=1.0):
    """
    Run a node as a program until SIGINT, SIGTERM or SIGHUP; return the exit status.

    Parameters
    ----------
    name : str
        The program's logger name for a refused configuration.
    make_node : callable
        ``make_node()`` returns the node, after ``rclpy.init(args)``.
    args : list of str, optional
        The command line for ``rclpy.init`` (default: ``sys.argv``).
    executor : callable
        Returns the executor the node is added to.
    body : callable, optional
        ``body(node, executor, stop)`` runs the program and returns its status
        (None: 0); ``stop`` is the threading.Event the signals set. Default:
        ``spin_until(executor, stop)``.
    errors, on_error
        Exceptions from start-up or ``body`` that end the program with status
        1; ``on_error(error)`` reports one (default: a fatal log line
        ``invalid configuration: ...`` on the logger ``name``).
    last_words : callable, optional
        ``last_words(node)``, before the executor and the node are destroyed.
    shutdown_timeout : float
        Seconds ``executor.shutdown`` waits for running callbacks.

    """
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.set()) for sig in SIGNALS}
    node = spinner = None
    status = 0
    try:
        # rcl logs '[ERROR] ... [rcl]: Failed to parse ...' before it raises; on_error's
        # one line says it instead.
        rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        finally:
            rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.UNSET)
        node = make_node()
        spinner = executor()
        spinner.add_node(node)
        if body is None:
            spin_until(spinner, stop)
        else:
            status = body(node, spinner, stop) or 0
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except errors as error:
        if on_error is None:
            rclpy.logging.get_logger(name).fatal(f'invalid configuration: {one_line(error)}')
        else:
            on_error(error)
        status = 1
    finally:
        stop.set()
        try:
            if node is not None and last_words is not None:
                last_words(node)
        finally:
            if spinner is not None:
                spinner.shutdown(timeout_sec=shutdown_timeout)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            sys.stderr.flush()
    return status
