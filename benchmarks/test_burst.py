"""
A burst of 1000 service calls and parameter changes while the node publishes at 500 Hz.

The node is the colcon-installed ``minjerk_node`` in its own process (its
real ``main()``: requests on the main thread, the stream in its publishing
process, stream.py), with ``stamped: true`` so every sample carries its
grid instant. Beside it, started the same way, a bare publisher
(benchmarks/baseline_publisher.py ``--stamped``: an rclpy timer and nothing
else) at the same rate. Gaps are measured on header stamps: the publishers'
own timing, what a controller subscribed beside them gets; arrival gaps at
this process (which also sends the burst) are printed, not asserted.

Each stream is recorded by a test/stamp_recorder.py of its own, a process
with SCHED_FIFO, as a real-time controller runs, not by this process: a
reliable subscriber starved of CPU (this process, busy with the burst on a
loaded machine) makes every DDS writer matched to it wait in publish(), and
so does another publisher to the same subscriber while the OS preempts it
in the middle of a write (the node's velocity publish measured up to 18 ms
and once 334 ms, its pose, with no subscriber, below 0.6 ms; BENCHMARKS.md,
"The 500 Hz burst"). Either would measure this process or the bare
publisher rather than the node. This process keeps only its ~/path
subscription.

The machine's own stalls are recorded beside them: the node's publishing
process is kept on one CPU (``stream_cpu_affinity``, as a real-time
deployment keeps it on a core of its own), and a test/stall_canary.py on
that CPU (and one on each other CPU, printed), with
SCHED_FIFO above the stream's, records every moment the CPU was taken from
it (the hypervisor not running that virtual CPU, an interrupt, a kernel
thread). A stall the canary saw kept the stream from running too.

What is measured: each gap between two consecutive writes of the node's
stream (consecutive DDS publication numbers, recorded with each sample)
less its overlap with the stalls the canary recorded on the stream's CPU
(what the machine took from it); asserted: none beyond GAP_PERIODS
periods, issue 9's bound. Over UDP it held in the 18 runs since the
change (with shared memory the stream stopped for 334 ms now and then:
Fast DDS's port check, dds_transport), at exactly 3.00 in two, raw
3-period gaps with no canary stall in them: not traced. Two suspects are
removed since: the stream's own threads at the sample loop's priority on
its CPU (a plan's install, DDS's work: each would run to its end before a
sample due; the loop is now one priority above them, stream.py), and, where
two suites share a machine, the other suite's stream at the same priority
on the same CPU, which the canaries, above both, cannot see: one of these
tests runs at a time on a machine (a lock file). Samples written and lost on the way
(missing numbers: a reliable writer keeps 10 samples, 20 ms, for a
recorder the machine holds up) are counted and printed, as is how long
after its instant each sample was written (the DDS source time). What is
asserted besides: every call answered, the stream in order on its grid. The
bare publisher's largest gap is printed, not compared: on a loaded machine a
stall can hit either process, and two processes' largest gaps cannot tell
which one it hit.

Every gap longer than one period is reduced by its stalls, so the printed
figure is what the stalls do not explain, also for gaps shorter than the
bound (BENCHMARKS.md, "The 500 Hz burst").

Where the system refuses SCHED_FIFO (no rtprio limit or CAP_SYS_NICE) the
canary cannot see what an ordinary process does to the stream, and the
stream has no real-time priority to hold the bound with: the reason is
printed and the node's largest gap is held to the bare publisher's plus
STALL_SECONDS (a request that blocked the stream - a lock, planning on the
stream's path - stops it for as long as the burst lasts, and fails this).
"""

import ast
import contextlib
import fcntl
import os
import re
import signal
import subprocess
import sys
import threading
import time

from conftest import call_future, REPO, wait_until
import numpy as np
import pytest
from rclpy.parameter import Parameter
from reliability_support import NS
from std_srvs.srv import Trigger

pytestmark = pytest.mark.timeout(180)

RATE = 500.0
PERIOD = 1.0 / RATE
CALLS = 1000
IN_FLIGHT = 8  # requests outstanding at once
GAP_PERIODS = 3.0  # issue 9's bound on the node's gaps beyond the machine's stalls
STALL_SECONDS = 1.0  # without SCHED_FIFO: the node's largest gap at most the bare one's + this
BARE = REPO / 'benchmarks' / 'baseline_publisher.py'
RECORDER = REPO / 'test' / 'stamp_recorder.py'
CANARY = REPO / 'test' / 'stall_canary.py'
# SCHED_FIFO priorities, above the default 50 of every other node's stream on the machine
# (other suites running at the same time): the stream's, its recorders' (the controller),
# and the canaries', above everything.
STREAM_PRIORITY = 80
RECORDER_PRIORITY = 70
CANARY_PRIORITY = 90
LOCK_PATH = '/tmp/minjerk_ros_test_burst.lock'  # one of these tests at a time per machine
LOCK_TIMEOUT = 600.0  # s

GOALS = ([0.0, 0.3], [0.3, 0.0], [0.2, 0.25], [0.05, 0.3])


def _requests(proc, stop):
    """Yield (kind, make_future, check) for the burst, cycling over ten kinds."""
    start_request = Trigger.Request()
    for i in range(CALLS):
        kind = i % 10
        goal = GOALS[(i // 10) % len(GOALS)]
        if kind in (0, 4, 7):
            yield 'start', lambda: proc.start.call_async(start_request), _start_ok
        elif kind == 1:
            yield 'goal', lambda g=goal: proc.parameters.set_parameters(
                [Parameter('goal', Parameter.Type.DOUBLE_ARRAY, g)]), _all_ok
        elif kind == 2:
            yield 'duration', lambda i=i: proc.parameters.set_parameters(
                [Parameter('duration', Parameter.Type.DOUBLE, 0.5 + (i % 7) * 0.1)]), _all_ok
        elif kind == 3:
            yield 'bad', lambda: proc.parameters.set_parameters(
                [Parameter('duration', Parameter.Type.DOUBLE, float('nan'))]), _refused
        elif kind == 5:
            yield 'get', lambda: proc.parameters.get_parameters(
                ['goal', 'via_points', 'duration', 'rate_hz']), _four_values
        elif kind == 6:
            yield 'via', lambda i=i: proc.parameters.set_parameters(
                [Parameter('via_points', Parameter.Type.DOUBLE_ARRAY,
                           [0.1, 0.2] if i % 20 < 10 else [])]), _all_ok
        elif kind == 8:
            yield 'stop', lambda: stop.call_async(Trigger.Request()), _trigger_ok
        else:
            yield 'atomic', lambda g=goal: proc.parameters.set_parameters_atomically([
                Parameter('goal', Parameter.Type.DOUBLE_ARRAY, g),
                Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, [0.12, 0.21])]), _atomic_ok


def _trigger_ok(response):
    return response.success, response.message


def _start_ok(response):
    # (A stop among the calls in flight cancels a start still planning: its designed reply.)
    return response.success or response.message == 'not started: cancelled by ~/stop', \
        response.message


def _all_ok(response):
    return all(r.successful for r in response.results), [r.reason for r in response.results]


def _refused(response):
    (result,) = response.results
    return not result.successful and 'duration' in result.reason, result.reason


def _four_values(response):
    return len(response.values) == 4, response.values


def _atomic_ok(response):
    return response.result.successful, response.result.reason


def _stalls(path):
    """Return a canary's scheduling ('' = as asked) and its stalls, an (n, 2) ns array."""
    lines = path.read_text().splitlines()
    assert lines and lines[0].startswith('scheduling '), f'{path}: {lines[:1]}'
    stalls = [tuple(map(int, line.split())) for line in lines[1:] if line.count(' ') == 1]
    scheduling = ast.literal_eval(lines[0][len('scheduling '):])
    return scheduling, np.array(stalls, dtype=np.int64).reshape(-1, 2)


def _within(stalls, begin, end):
    """Return the stalls that overlap ``[begin, end]``, as a list of pairs."""
    return stalls[(stalls[:, 1] > begin) & (stalls[:, 0] < end)].tolist()


def unexplained_ns(stamps, stalls, period_ns):
    """
    Return each gap between ``stamps`` less its overlap with ``stalls`` (ns).

    ``stalls`` are disjoint ``[begin, end]`` intervals of one CPU (a canary's).
    Every gap longer than one period is reduced (a gap of one period is the
    grid's, whatever stalled inside it).
    """
    gaps = np.diff(stamps)
    (long,) = np.nonzero(gaps > period_ns)
    begin, end = stamps[long, None], stamps[long + 1, None]
    overlap = np.clip(np.minimum(end, stalls[None, :, 1]) -
                      np.maximum(begin, stalls[None, :, 0]), 0, None).sum(axis=1)
    gaps[long] -= overlap
    return gaps


def test_unexplained_gaps_against_a_time_mask():
    # Independent: each gap's nanoseconds not covered by a stall, counted on a mask.
    rng = np.random.default_rng(9)
    period = 2000
    for _ in range(200):
        stamps = np.cumsum(rng.integers(1, 6, size=30)) * period
        edges = np.sort(rng.choice(int(stamps[-1]) + 3000, size=2 * rng.integers(0, 8),
                                   replace=False))
        stalls = edges.reshape(-1, 2).astype(np.int64)
        covered = np.zeros(int(stamps[-1]) + 3001, dtype=bool)
        for begin, end in stalls:
            covered[begin:end] = True
        expected = [b - a if b - a <= period else (b - a) - int(covered[a:b].sum())
                    for a, b in zip(stamps[:-1], stamps[1:])]
        assert unexplained_ns(stamps, stalls, period).tolist() == expected


class Recording:
    """A stamp recorder's file, read as it grows: stamps and linear velocities."""

    def __init__(self, path):
        self.path = path
        self.scheduling = None
        self.stamps, self.velocities = [], []
        self.sources, self.sequences = [], []  # the writer's: time of the write, number
        self._offset = 0

    def read(self):
        """Take in the lines written since the last read; return self."""
        if not self.path.exists():
            return self
        with open(self.path) as stream:
            stream.seek(self._offset)
            text = stream.read()
        complete = text[:text.rfind('\n') + 1]
        self._offset += len(complete)
        for line in complete.splitlines():
            if line.startswith('scheduling '):
                self.scheduling = line[len('scheduling '):]
                continue
            _, stamp, x, y, z, source, sequence = line.split()
            self.stamps.append(int(stamp))
            self.velocities.append((float(x), float(y), float(z)))
            self.sources.append(int(source))
            self.sequences.append(int(sequence))
        return self


class Recordings:
    """The node's and the bare publisher's recordings."""

    def __init__(self, node, bare):
        self.node_file, self.bare_file = node, bare

    def read(self):
        """Read both; return self."""
        self.node_file.read()
        self.bare_file.read()
        return self

    @property
    def node(self):
        """Return the node's stamps."""
        return self.node_file.stamps

    @property
    def velocities(self):
        """Return the node's linear velocities."""
        return self.node_file.velocities

    @property
    def bare(self):
        """Return the bare publisher's stamps."""
        return self.bare_file.stamps

    @property
    def scheduling(self):
        """Return why a recorder is not on SCHED_FIFO ('' if both are)."""
        return self.node_file.scheduling or self.bare_file.scheduling


@contextlib.contextmanager
def _alone_on_this_machine(path=LOCK_PATH, timeout=LOCK_TIMEOUT):
    """
    Hold the machine-wide lock of this test; yield the seconds waited for it.

    Two suites at once on one machine would run two of these tests' streams
    at STREAM_PRIORITY on the same CPU, each delaying the other, and the
    canaries, above both, cannot see it (a real deployment keeps one stream
    per reserved core). The kernel releases the lock when its holder dies.
    """
    with open(path, 'a') as lock:
        began = time.monotonic()
        deadline = began + timeout
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    pytest.fail(f'{path} held by another run of this test for {timeout} s')
                time.sleep(0.5)
        try:
            yield time.monotonic() - began
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def test_one_burst_at_a_time_on_a_machine(tmp_path):
    path, entered = tmp_path / 'lock', []
    with _alone_on_this_machine(path):
        # A second holder (another suite: another open file) waits, and gives up.
        began = time.monotonic()
        with pytest.raises(pytest.fail.Exception, match='held by another run'):
            with _alone_on_this_machine(path, timeout=1.0):
                entered.append('while held')
        assert time.monotonic() - began >= 1.0
    with _alone_on_this_machine(path, timeout=60.0):  # released
        entered.append('after')
    assert entered == ['after']


def test_burst_of_calls_while_publishing_at_500_hz(node_process, installed, tmp_path, capsys):
    with _alone_on_this_machine() as waited:
        _burst_test(node_process, installed, tmp_path, capsys, waited)


def _burst_test(node_process, installed, tmp_path, capsys, waited):
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1]  # the stream's
    processes = [subprocess.Popen(
        [sys.executable, str(CANARY), str(tmp_path / f'canary{c}.txt'), str(c),
         str(CANARY_PRIORITY)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for c in allowed]
    try:
        # No speed limits: the burst's short durations are about timing, not refusals.
        proc = node_process('-p', 'stamped:=true', '-p', f'rate_hz:={RATE}',
                            '-p', 'stop_duration:=0.1', '-p', 'max_velocity:=0.0',
                            '-p', 'max_acceleration:=0.0',
                            '-p', f'stream_cpu_affinity:=[{cpu}]',
                            '-p', f'stream_priority:={STREAM_PRIORITY}')
        bare = subprocess.Popen(
            [sys.executable, str(BARE), '--rate', repr(RATE), '--stamped', '--ros-args',
             '-r', 'reference_velocity:=bare_velocity'],
            env=installed.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        processes.append(bare)
        for topic in ('reference_velocity', 'bare_velocity'):
            processes.append(subprocess.Popen(
                [sys.executable, str(RECORDER), str(tmp_path / f'{topic}.txt'),
                 str(RECORDER_PRIORITY), topic],
                env=installed.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _run_burst(proc, bare, Recordings(Recording(tmp_path / 'reference_velocity.txt'),
                                          Recording(tmp_path / 'bare_velocity.txt')),
                   {c: tmp_path / f'canary{c}.txt' for c in allowed}, cpu, capsys, waited)
    finally:
        _end_all(processes)


def _end_all(processes, timeout=10.0):
    """SIGINT every process, SIGKILL those still there after ``timeout``; all are reaped."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for process in processes:
        try:
            process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            process.kill()
    left = []
    for process in processes:
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            left.append(process.args)
    assert not left, f'still running after SIGKILL: {left}'


def _run_burst(proc, bare, recording, canary_files, cpu, capsys, waited):
    # This process does not subscribe to the stream (see the module docstring).
    proc.drop_velocity_subscription()
    stop = proc.client.create_client(Trigger, 'minjerk/stop')
    assert stop.wait_for_service(timeout_sec=20.0)
    assert wait_until(lambda: len(recording.read().bare) > 50 and len(recording.node) > 50,
                      20.0, step=0.05), \
        f'no stream recorded: {len(recording.node)} samples from the node, ' \
        f'{len(recording.bare)} from the bare publisher; node log: {proc.stderr()[-2000:]}'
    first = len(recording.node)
    first_bare = len(recording.bare)
    began = time.monotonic()
    pending = []
    answered = {}
    trips = []

    def finish():
        kind, sent, future, check, done = pending.pop(0)
        response = call_future(future, timeout=10.0)
        # The round trip is taken in the future's own done callback, which may run
        # after the one call_future waited for: wait for it too (bounded).
        assert done[1].wait(5.0), 'done callback did not run'
        trips.append(done[0] - sent)
        ok, detail = check(response)
        assert ok, (kind, detail)
        answered[kind] = answered.get(kind, 0) + 1

    def on_done(done):
        done[0] = time.perf_counter()
        done[1].set()

    for kind, make, check in _requests(proc, stop):
        while len(pending) >= IN_FLIGHT:
            finish()
        done = [None, threading.Event()]
        sent = time.perf_counter()
        future = make()
        future.add_done_callback(lambda _, d=done: on_done(d))
        pending.append((kind, sent, future, check, done))
    while pending:
        finish()
    burst_seconds = time.monotonic() - began
    ended_ns = time.time_ns()  # the node clock is the system clock (no sim time)
    assert sum(answered.values()) == CALLS, answered
    assert proc.process.poll() is None, proc.stderr()
    assert bare.poll() is None

    # The stream during the burst: wait (bounded) until the samples stamped after
    # its end have arrived; a fixed sleep missed some on a loaded machine.
    assert wait_until(lambda: recording.read().node[-1] >= ended_ns and
                      recording.bare[-1] >= ended_ns, timeout=20.0, step=0.05), \
        'the stream stopped'
    stamps = np.array(recording.node[first:], dtype=np.int64)
    assert np.all(np.diff(stamps) > 0), 'samples out of order or repeated'
    stamp_gaps = np.diff(stamps) / NS
    window = (stamps[-1] - stamps[0]) / NS
    # The bare publisher's samples over the same stretch of time (same clock).
    bare = np.array(recording.bare[first_bare:], dtype=np.int64)
    bare = bare[(bare >= stamps[0]) & (bare <= stamps[-1])]
    # An ordinary-priority process: on a loaded machine its rate falls far below the
    # node's. Only a figure here; the comparison without SCHED_FIFO needs it.
    bare_rate = len(bare) / window
    bare_gaps = np.diff(np.concatenate(([stamps[0]], bare, [stamps[-1]]))) / NS
    largest, bare_largest = stamp_gaps.max() / PERIOD, bare_gaps.max() / PERIOD
    # Printed past pytest's capture: every run's figures are in its log.
    report = [f'\n[minjerk] burst: waited {waited:.1f} s for {LOCK_PATH}']
    report.append(
        f'[minjerk] burst: {CALLS} calls ({answered}) in {burst_seconds:.2f} s, '
        f'round trip p50 {np.median(trips) * 1e3:.1f} ms, max {np.max(trips) * 1e3:.1f} ms; '
        f'node: {len(stamps)} samples over {window:.2f} s ({(len(stamps) - 1) / window:.1f} Hz)'
        f', largest gap {largest:.2f} periods, '
        f'gaps > 1.5 periods: {int(np.sum(stamp_gaps > 1.5 * PERIOD))}; bare publisher: '
        f'{len(bare)} samples ({(len(bare) - 1) / window:.1f} Hz), largest gap '
        f'{bare_largest:.2f} periods; recorder: {recording.scheduling or "SCHED_FIFO"}')
    assert window >= burst_seconds - 0.5
    # The machine's stalls over the same stretch, on the stream's CPU and the others.
    stalls, refused = {}, set()
    for c, path in canary_files.items():
        scheduling, found = _stalls(path)
        refused |= {scheduling} - {''}
        stalls[c] = np.array(_within(found, stamps[0], stamps[-1]),
                             dtype=np.int64).reshape(-1, 2)
    left = unexplained_ns(stamps, stalls[cpu], int(PERIOD * NS)) / NS / PERIOD
    # A gap between two consecutive writes is the publisher's; one across missing
    # publication numbers was written and lost on the way to the recorder (a reliable
    # writer keeps 10 samples, 20 ms, for a reader the machine holds up).
    taken = slice(first, first + len(stamps))
    sequences = np.array(recording.node_file.sequences[taken], dtype=np.int64)
    numbered = bool(np.all(sequences >= 0))
    steps = np.diff(sequences) if numbered else np.ones(len(stamps) - 1, dtype=np.int64)
    assert np.all(steps >= 1), 'publication numbers out of order'
    written = steps == 1
    worst = int(np.argmax(np.where(written, left, 0.0)))
    lost_worst = int(np.argmax(np.where(written, 0.0, stamp_gaps)))
    sources = np.array(recording.node_file.sources[taken], dtype=np.int64)
    late = (sources - stamps)[sources > 0] / NS * 1e3
    report.append('[minjerk] burst: machine stalls (canary, > 1 ms): ' + ', '.join(
        f'CPU {c}{" (the stream)" if c == cpu else ""} {len(found)}, largest '
        f'{(np.diff(found).max() if len(found) else 0) / NS * 1e3:.1f} ms'
        for c, found in stalls.items()) +
        f'; node gap beyond them: largest {left[worst]:.2f} periods (that gap '
        f'{stamp_gaps[worst] / PERIOD:.2f}); bound {GAP_PERIODS} periods: '
        f'{"held" if left[worst] <= GAP_PERIODS else "NOT held"}')
    written_at = 'unknown'
    if len(late):
        written_at = (f'{np.median(late):.3f} / {np.percentile(late, 99):.3f} / '
                      f'{late.max():.3f} ms')
    lost = "; no publication numbers: every gap counted as the publisher's"
    if numbered:
        lost = (f'; lost on the way to the recorder: {int(np.sum(steps - 1))} samples in '
                f'{int(np.sum(~written))} gaps')
        if not written.all():
            lost += f', the largest {stamp_gaps[lost_worst] / PERIOD:.2f} periods'
    report.append('[minjerk] burst: written after their instants (DDS source time) '
                  f'p50 / p99 / max {written_at}{lost}')
    if refused:  # no SCHED_FIFO here: neither the canaries nor the stream can have it
        report.append(f'[minjerk] burst: the canaries have no SCHED_FIFO ({refused}): the '
                      f'bound is not asserted, liveness is')
    with capsys.disabled():
        print('\n'.join(report))
    if refused:
        assert bare_rate > 0.2 * RATE, f'the bare publisher stopped ({bare_rate:.1f} Hz)'
        assert largest <= bare_largest + STALL_SECONDS * RATE, \
            f'largest gap {largest:.2f} periods, bare publisher {bare_largest:.2f} in the ' \
            f'same run; node log: {proc.stderr()[-2000:]}'
    else:
        assert 'the publishing process runs with' not in proc.stderr(), proc.stderr()
        around = _within(stalls[cpu], stamps[worst], stamps[worst + 1])
        assert left[worst] <= GAP_PERIODS, (
            f'a gap of {stamp_gaps[worst] / PERIOD:.2f} periods between two consecutive '
            f"writes of the node's stream at "
            f"{stamps[worst] / NS!r} s, {left[worst]:.2f} of them beyond the machine's stalls "
            f"on its CPU {cpu} ({around}); bare publisher's largest gap "
            f'{bare_largest:.2f}; node log: {proc.stderr()[-2000:]}')

    # Still responsive: one last movement from wherever the burst left the reference,
    # to a known goal, ends there at rest.
    (result,) = call_future(proc.parameters.set_parameters(
        [Parameter('goal', Parameter.Type.DOUBLE_ARRAY, [0.0, 0.3])])).results
    assert result.successful, result.reason
    response = call_future(proc.start.call_async(Trigger.Request()))
    assert response.success, response.message
    count = len(recording.read().node)
    # The movement's start on the node clock and its duration, from the reply.
    sec, nanosec = re.search(r'~/plan stamp (\d+)\.(\d{9}) s', response.message).groups()
    duration = float(re.search(r'duration=(\S+) s', response.message).group(1))
    end_ns = int(sec) * NS + int(nanosec) + int(round(duration * NS))
    assert wait_until(lambda: recording.read().node[-1] >= end_ns + int(0.2 * NS),
                      timeout=10.0 + (end_ns - time.time_ns()) / NS, step=0.05)
    assert recording.velocities[-1] == (0.0, 0.0, 0.0)
    assert any(v != (0.0, 0.0, 0.0) for v in recording.velocities[count:])
    status, stderr = proc.finish(signal.SIGINT)
    assert status == 0, stderr
    assert 'Traceback' not in stderr, stderr
