"""
Record when a CPU was taken from real-time processes: the machine's own stalls.

Run as its own process by test_burst.py::

    python stall_canary.py OUT CPU PRIORITY

It keeps itself on CPU (sched_setaffinity) with SCHED_FIFO at PRIORITY,
above the stream's, and wakes every WAKE_SECONDS. Whatever keeps it from
waking on time - the hypervisor not running that virtual CPU (steal), an
interrupt or a kernel thread of higher priority - keeps every process of
lower priority on that CPU from running too. Each wake-up more than
STALL_NS after the previous one is appended to OUT as ``<due ns> <now ns>``
(CLOCK_REALTIME, the clock of the node's stamps): from when it was due
(the previous wake-up plus its sleep) to when it ran, the time the CPU was
taken from it; the first line is ``scheduling <reason or ''>``. Its own
writes are not counted: the next interval starts after each one. SIGINT or
SIGTERM ends it.
"""

import os
import signal
import sys
import time

WAKE_NS = 500_000
WAKE_SECONDS = WAKE_NS / 1e9  # the sleep asked for (0.5 ms)
STALL_NS = 1_000_000  # a wake-up this late is a stall (twice the period)


def main(argv):
    """Watch the CPU until SIGINT/SIGTERM; return the exit status."""
    out, cpu, priority = argv[0], int(argv[1]), int(argv[2])
    done = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.append(True))
    try:
        os.sched_setaffinity(0, {cpu})
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        scheduling = ''
    except OSError as error:
        scheduling = f'{type(error).__name__}: {error}'
    with open(out, 'w', buffering=1) as stream:
        stream.write(f'scheduling {scheduling!r}\n')
        previous = time.time_ns()
        while not done:
            time.sleep(WAKE_SECONDS)
            now = time.time_ns()
            if now - previous > STALL_NS:
                stream.write(f'{previous + WAKE_NS} {now}\n')
                now = time.time_ns()  # a write that blocked is not the machine's stall
            previous = now
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
