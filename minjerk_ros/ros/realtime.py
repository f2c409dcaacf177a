"""
Real-time scheduling of the calling process: SCHED_FIFO priorities and CPU affinity.

ROS-free (Linux's scheduler calls through ``os``). The stream node gives its
sample loop ``SCHED_FIFO`` at ``stream_priority`` and every other thread of
its process one below (``helper_priority``), once it has set up at the normal
scheduler: its imports and DDS set-up take about half a second of CPU, which
at real-time priority is taken from other real-time processes on that CPU.
At one priority on one CPU a thread runs until it blocks, so a plan's
install or a burst of discovery traffic would otherwise run before a sample
that came due. ``use_cpus`` keeps the process on ``stream_cpu_affinity``.
"""

import os
import threading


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


def helper_priority(priority):
    """Return the SCHED_FIFO priority of the publishing process's threads but its loop."""
    return max(1, priority - 1)
