"""Ending the subprocesses the demo and the loop start, as Ctrl-C in a terminal would."""

import signal
import subprocess

__all__ = ['interrupt']


def interrupt(process, timeout=10.0, abort_timeout=2.0):
    """
    Send SIGINT to a subprocess and wait for it; return its exit status.

    One still running after ``timeout`` s gets SIGABRT (with
    ``PYTHONFAULTHANDLER`` set its Python stacks go to its log), then SIGKILL
    after ``abort_timeout`` s more; None is returned then: it did not end on
    its own.
    """
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
        try:
            process.wait(timeout=abort_timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        return None
