"""
The README's Python snippets run exactly as shown, taken from README.md.

* "From Python": against the installed node (a subprocess), in the
  environment ``source install/setup.bash`` gives, from a directory outside
  the repository; it prints the ``~/start`` answer the README shows and the
  stream, and Ctrl-C (SIGINT) ends it with exit status 0 and no traceback.
* "Python API": runs with the installed package and prints what its
  comment says; without the installed package on the path, its import fails
  (why the README says what to source).
"""

import os
from pathlib import Path
import re
import signal
import subprocess
import sys

from conftest import REPO, wait_until
import pytest

pytestmark = pytest.mark.timeout(120)

README = REPO / 'README.md'


def snippet(heading):
    """Return the first ```python block after the README heading ``heading``."""
    text = README.read_text()
    start = text.index(f'\n{heading}\n')
    match = re.compile(r'^```python\n(.*?)^```$', re.S | re.M).search(text, start)
    assert match, f'no python block after {heading!r}'
    return match.group(1)


def _run_until(command, env, cwd, stdout_path, stderr_path):
    with open(stdout_path, 'w') as out, open(stderr_path, 'w') as err:
        return subprocess.Popen(command, env=env, cwd=cwd, stdout=out, stderr=err)


def test_from_python_runs_as_shown_and_ends_cleanly_on_ctrl_c(
        node_process, installed, tmp_path):
    node_process()  # the installed node with config/minjerk.yaml, streaming
    code = snippet('## From Python')
    (tmp_path / 'controller.py').write_text(code)
    comment = re.search(r'^    # (started to .*), \.\.\.$', code, re.M).group(1)
    expected = comment.split(':')[0]  # 'started to [0.3, 0.0] m'
    env = dict(installed.env, PYTHONUNBUFFERED='1')
    out_path, err_path = tmp_path / 'out.txt', tmp_path / 'err.txt'
    process = _run_until([sys.executable, 'controller.py'], env, tmp_path, out_path, err_path)
    try:
        def moving():
            lines = out_path.read_text().splitlines()
            return any(line.startswith(expected) for line in lines) and sum(
                1 for line in lines if line.startswith('v = ') and '+0.0000, +0.0000' not in
                line) >= 10
        assert wait_until(moving, timeout=30.0), (out_path.read_text()[-2000:],
                                                  err_path.read_text())
        process.send_signal(signal.SIGINT)
        status = process.wait(timeout=15.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10.0)
    stderr = err_path.read_text()
    assert status == 0, stderr
    assert 'Traceback' not in stderr and 'Exception' not in stderr, stderr
    # The numbers the README's comment shows are the printed ones, to the comment's digits.
    (started,) = [line for line in out_path.read_text().splitlines()
                  if line.startswith(expected)]
    for name, shown in re.findall(r'(\w+)=([-\d.]+)', comment):
        printed = re.search(rf'\b{name}=([-\d.]+)', started).group(1)
        digits = len(shown.split('.')[1]) if '.' in shown else 0
        assert round(float(printed), digits) == float(shown), (name, started)


def test_python_api_runs_as_shown(installed, tmp_path):
    code = snippet('## Python API')
    (tmp_path / 'api.py').write_text(code)
    result = subprocess.run([sys.executable, 'api.py'], env=installed.env, cwd=tmp_path,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    printed = re.search(r'print\(error\)\s+# (.*)$', code, re.M).group(1)
    assert result.stdout.splitlines() == [printed]
    # Without the installed package (nothing sourced, outside the repository): no module.
    bare = {k: v for k, v in installed.env.items() if k not in ('PYTHONPATH',)}
    bare['PYTHONPATH'] = os.pathsep.join(
        p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep)
        if p and Path(p).resolve() != REPO)
    result = subprocess.run([sys.executable, 'api.py'], env=bare, cwd=tmp_path,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and "No module named 'minjerk_ros'" in result.stderr
