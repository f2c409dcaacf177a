"""
Trace the scheduler on the stream's CPU during one test_burst run; print what held the stream.

Needs root and tracefs (mounted at /sys/kernel/tracing if it is not)::

    sudo .venv/bin/python benchmarks/trace_burst.py --out /tmp/trace/t1

runs ``pytest -s test/test_burst.py`` with ``--basetemp OUT/basetemp`` while
the kernel records sched_switch / sched_wakeup / IRQ events of the last
CPU (the one test_burst keeps the stream on), then prints, from the
recordings and the trace:

* the canary's stalls and the node's gaps, raw and beyond the stalls (each
  gap longer than one period less its overlap with the stalls, as the test
  asserts);
* for the largest remainders, who ran on that CPU during the gap;
* the stream's sample thread (the busiest thread at the stream's priority):
  its first switch-in after each published stamp, and how long each run
  on the CPU lasted.

``--analyse OUT`` prints the same for an earlier run without running it.
The trace of a 40 s run is about 100 MB of text.
"""

import argparse
import collections
import os
from pathlib import Path
import re
import subprocess
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TRACING = Path('/sys/kernel/tracing')
EVENTS = ('sched:sched_switch', 'sched:sched_wakeup', 'irq:irq_handler_entry',
          'irq:irq_handler_exit', 'irq:softirq_entry', 'irq:softirq_exit')
PERIOD_NS = 2_000_000  # test_burst's 500 Hz
STREAM_PRIO = 99 - 80  # the kernel's prio of SCHED_FIFO 80, test_burst's stream_priority
LINE = re.compile(r'^\s*(.+?)-(\d+)\s+\[(\d+)\]\s+\S+\s+(\d+\.\d+): (\w+): (.*)$')
SWITCH = re.compile(r'prev_comm=(.*) prev_pid=(\d+) prev_prio=(\d+) prev_state=(\S+) ==> '
                    r'next_comm=(.*) next_pid=(\d+) next_prio=(\d+)')


def _write(name, text):
    (TRACING / name).write_text(text)


def _marker(cpu):
    # Written from the traced CPU: the kernel refuses a marker (EBADF) from a CPU
    # that tracing_cpumask leaves out.
    allowed = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    try:
        _write('trace_marker', f'REALTIME {time.time_ns()} MONO {time.monotonic_ns()}\n')
    finally:
        os.sched_setaffinity(0, allowed)


def run(out):
    """Run test_burst with the last CPU traced; leave the trace and recordings in ``out``."""
    if not (TRACING / 'trace').exists():
        subprocess.run(['mount', '-t', 'tracefs', 'nodev', str(TRACING)], check=True)
    cpu = max(os.sched_getaffinity(0))
    out.mkdir(parents=True, exist_ok=True)
    _write('tracing_on', '0')
    _write('trace_clock', 'mono')
    _write('tracing_cpumask', f'{1 << cpu:x}')
    _write('buffer_size_kb', '400000')
    _write('set_event', '\n'.join(EVENTS) + '\n')
    _write('trace', '')
    _write('tracing_on', '1')
    _marker(cpu)
    try:
        result = subprocess.run(
            [sys.executable, '-m', 'pytest', '-q', '-s', '-p', 'no:cacheprovider',
             'test/test_burst.py', '--basetemp', str(out / 'basetemp')],
            cwd=REPO, capture_output=True, text=True, timeout=900)
    finally:
        _marker(cpu)
        _write('tracing_on', '0')
        (out / 'trace.txt').write_text((TRACING / 'trace').read_text())
        _write('trace', '')
        _write('set_event', '')
    (out / 'pytest.txt').write_text(result.stdout + result.stderr)
    print(f'pytest exit status {result.returncode}')
    for line in result.stdout.splitlines():
        if line.startswith('[minjerk] burst'):
            print(line)


def _recordings(out):
    (run_dir,) = {p.parent for p in (out / 'basetemp').glob('*/reference_velocity.txt')
                  if not p.parent.name.endswith('current')}
    stamps = np.array([int(line.split()[1]) for line in
                       (run_dir / 'reference_velocity.txt').read_text().splitlines()
                       if not line.startswith('scheduling')], dtype=np.int64)
    cpu = max(int(p.stem[len('canary'):]) for p in run_dir.glob('canary*.txt'))
    stalls = np.array([[int(v) for v in line.split()] for line in
                       (run_dir / f'canary{cpu}.txt').read_text().splitlines()
                       if not line.startswith('scheduling')], dtype=np.int64).reshape(-1, 2)
    return stamps, stalls


def _events(out):
    """Return [(realtime ns, comm, pid, event, details)] of the trace."""
    events, offset = [], None
    for line in (out / 'trace.txt').read_text().splitlines():
        match = LINE.match(line)
        if not match:
            continue
        if offset is None:
            mark = re.search(r'REALTIME (\d+) MONO (\d+)', line)
            if mark:
                offset = int(mark.group(1)) - int(mark.group(2))
            continue
        events.append((int(round(float(match.group(4)) * 1e9)) + offset, match.group(1),
                       int(match.group(2)), match.group(5), match.group(6)))
    return events


def analyse(out, worst=5):
    """Print the gaps, what ran in the worst ones, and the stream thread's timing."""
    stamps, stalls = _recordings(out)
    gaps = np.diff(stamps)
    overlap = np.array([np.clip(np.minimum(b, stalls[:, 1]) - np.maximum(a, stalls[:, 0]),
                                0, None).sum() if b - a > PERIOD_NS else 0
                        for a, b in zip(stamps[:-1], stamps[1:])])
    left = gaps - overlap
    print(f'{len(stamps)} samples; canary stalls on the stream CPU: {len(stalls)}, largest '
          f'{np.diff(stalls).max(initial=0) / 1e6:.1f} ms; raw largest gap '
          f'{gaps.max() / PERIOD_NS:.2f} periods, gaps > 2.5 periods: '
          f'{int(np.sum(gaps > 2.5 * PERIOD_NS))}; largest beyond the stalls '
          f'{left.max() / PERIOD_NS:.2f} periods')
    events = _events(out)
    times = np.array([e[0] for e in events])
    for i in np.argsort(-left)[:worst]:
        lo, hi = np.searchsorted(times, [stamps[i] + PERIOD_NS // 2, stamps[i + 1]])
        ran, since = collections.Counter(), stamps[i] + PERIOD_NS // 2
        for t, _, _, kind, details in events[lo:hi]:
            if kind == 'sched_switch':
                prev = SWITCH.search(details)
                ran[(prev.group(1), int(prev.group(2)), int(prev.group(3)))] += t - since
                since = t
        print(f'gap {gaps[i] / PERIOD_NS:.2f} periods at {stamps[i] / 1e9:.3f} s, '
              f'{left[i] / PERIOD_NS:.2f} beyond the stalls; ran (comm, tid, prio): ' +
              ', '.join(f'{k} {v / 1e6:.2f} ms' for k, v in ran.most_common(5)))
    threads = collections.Counter(int(m.group(6)) for m in (
        SWITCH.search(e[4]) for e in events if e[3] == 'sched_switch')
        if int(m.group(7)) == STREAM_PRIO)
    if not threads:
        print('no thread at the stream priority in the trace')
        return
    tid = threads.most_common(1)[0][0]
    runs, began = [], None
    for t, _, _, kind, details in events:
        if kind != 'sched_switch':
            continue
        switch = SWITCH.search(details)
        if int(switch.group(6)) == tid:
            began = t
        elif int(switch.group(2)) == tid and began is not None:
            runs.append((began, t))
            began = None
    runs = np.array(runs, dtype=np.int64)
    index = np.searchsorted(runs[:, 0], stamps)
    late = runs[index[index < len(runs)], 0] - stamps[index < len(runs)]
    lengths = runs[:, 1] - runs[:, 0]
    print(f'stream thread {tid}: switched in after each instant p50 / p99 / max '
          f'{np.median(late) / 1e3:.0f} us / {np.percentile(late, 99) / 1e3:.0f} us / '
          f'{late.max() / 1e3:.0f} us; each run p50 / p99 / max '
          f'{np.median(lengths) / 1e3:.0f} us / {np.percentile(lengths, 99) / 1e3:.0f} us / '
          f'{lengths.max() / 1e3:.0f} us')


def main(argv=None):
    """Run (or only analyse) a traced test_burst."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--out', type=Path, help='run, keep everything here, analyse')
    group.add_argument('--analyse', type=Path, help='analyse an earlier --out')
    parser.add_argument('--worst', type=int, default=5, help='gaps to show in detail')
    args = parser.parse_args(argv)
    if args.out is not None:
        run(args.out)
    analyse(args.out or args.analyse, args.worst)


if __name__ == '__main__':
    main()
