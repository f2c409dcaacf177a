"""
The README's and docs/interface.md's snippets run exactly as shown, taken from the files.

* "From Python with rclpy alone" (docs/interface.md): against the installed
  node (a subprocess), in the environment ``source install/setup.bash``
  gives, from a directory outside the repository; it prints the ``~/start``
  answer its comment shows and the stream, and Ctrl-C (SIGINT) ends it with
  exit status 0 and no traceback.
* "The planning core" (docs/interface.md): runs with the installed package
  and prints what its comment says; without the installed package on the
  path, its import fails (why the text says what to source).
* The README's command-line tasks, replayed in order with ``ros2 param
  set``'s typing against the installed node.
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
INTERFACE = REPO / 'docs' / 'interface.md'
RCLPY_ALONE = '## From Python with rclpy alone'
PLANNING_CORE = '## The planning core (`minjerk_ros.trajectory`, no ROS)'


def snippet(heading, path=README):
    """Return the first ```python block after the heading ``heading`` of ``path``."""
    text = path.read_text()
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
    code = snippet(RCLPY_ALONE, INTERFACE)
    (tmp_path / 'controller.py').write_text(code)
    comment = re.search(r'^    # (started to .*), \.\.\.$', code, re.M).group(1)
    expected = comment.split(':')[0]  # 'started to [0.3, 0.0] m'
    # PYTHONFAULTHANDLER: should it hang after Ctrl-C, SIGABRT makes it print where.
    env = dict(installed.env, PYTHONUNBUFFERED='1', PYTHONFAULTHANDLER='1')
    out_path, err_path = tmp_path / 'out.txt', tmp_path / 'err.txt'
    process = _run_until([sys.executable, 'controller.py'], env, tmp_path, out_path, err_path)
    try:
        # Started, and then the moving stream printed, or at least 2 s of stream
        # (the 1 s movement and after): which samples reach a process starved on a
        # loaded machine is luck (a run printed only the zeros after the movement);
        # the count of moving samples is printed.
        def streaming():
            lines = out_path.read_text().splitlines()
            starts = [i for i, line in enumerate(lines) if line.startswith(expected)]
            after = [line for line in lines[starts[0]:] if line.startswith('v = ')] \
                if starts else []
            return starts and (len(after) >= 200 or sum(
                1 for line in after if '+0.0000, +0.0000' not in line) >= 10)
        assert wait_until(streaming, timeout=30.0), (out_path.read_text()[-2000:],
                                                     err_path.read_text())
        moving = [line for line in out_path.read_text().splitlines()
                  if line.startswith('v = ') and '+0.0000, +0.0000' not in line]
        print(f'\n[minjerk] From Python: {len(moving)} moving samples printed')
        process.send_signal(signal.SIGINT)
        try:
            status = process.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGABRT)  # the threads' stacks, to stderr
            process.wait(timeout=10.0)
            pytest.fail(f'still running 15 s after SIGINT; its stacks:\n{err_path.read_text()}')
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
    code = snippet(PLANNING_CORE, INTERFACE)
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


def _ros2cli_value(text):
    """ros2param.api.get_parameter_value: the ParameterValue `ros2 param set` sends for text."""
    from rcl_interfaces.msg import ParameterType as T, ParameterValue
    import yaml
    value = ParameterValue(type=T.PARAMETER_STRING, string_value=text)
    try:
        loaded = yaml.safe_load(text)
    except yaml.parser.ParserError:
        return value
    kinds = [(bool, T.PARAMETER_BOOL, 'bool_value'), (int, T.PARAMETER_INTEGER, 'integer_value'),
             (float, T.PARAMETER_DOUBLE, 'double_value')]
    for kind, type_, field in kinds:
        if isinstance(loaded, kind):
            return ParameterValue(type=type_, **{field: loaded})
    if isinstance(loaded, list):
        arrays = [(bool, T.PARAMETER_BOOL_ARRAY, 'bool_array_value'),
                  (int, T.PARAMETER_INTEGER_ARRAY, 'integer_array_value'),
                  (float, T.PARAMETER_DOUBLE_ARRAY, 'double_array_value'),
                  (str, T.PARAMETER_STRING_ARRAY, 'string_array_value')]
        for kind, type_, field in arrays:
            if all(isinstance(v, kind) for v in loaded):
                return ParameterValue(type=type_, **{field: loaded})
    return value


def _bash_blocks(heading):
    """Return the ```bash blocks of the README section ``heading`` (to the next heading)."""
    text = README.read_text()
    start = text.index(f'\n{heading}\n')
    end = text.index('\n#', start + 1)
    return re.findall(r'^```bash\n(.*?)^```$', text[start:end], re.S | re.M)


def test_the_command_line_sequence_works_when_pasted_in_order(node_process):
    import shlex
    import time
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterValue
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    from std_srvs.srv import Trigger
    from conftest import call_future
    run, echo = _bash_blocks('### Run the planner and watch the reference')
    sequence, atomic = _bash_blocks('### Move and stop from the command line')
    assert 'config/minjerk.yaml' in run  # what node_process starts (the installed copy)
    assert echo.split()[:4] == ['ros2', 'topic', 'echo', '/reference_velocity']
    proc = node_process()  # terminal 1; its subscription is terminal 2, started before
    client = proc.client
    set_client = client.create_client(SetParameters, '/minjerk/set_parameters')
    trigger = {name: client.create_client(Trigger, f'/minjerk/{name}')
               for name in ('start', 'stop')}
    for service in (set_client, *trigger.values()):
        assert service.wait_for_service(timeout_sec=10.0)
    answers = []
    for line in sequence.strip().splitlines():  # terminal 3
        words = shlex.split(line)
        if words[:3] == ['ros2', 'param', 'set']:
            node, name, text = words[3:]
            assert node == '/minjerk'
            request = SetParameters.Request(
                parameters=[ParameterMsg(name=name, value=_ros2cli_value(text))])
            (result,) = call_future(set_client.call_async(request), 10.0).results
            assert result.successful, (line, result.reason)
        elif words[:3] == ['ros2', 'service', 'call']:
            service, kind = words[3:]
            assert kind == 'std_srvs/srv/Trigger'
            answers.append((time.monotonic(), len(proc.velocities), call_future(
                trigger[service.rsplit('/', 1)[1]].call_async(Trigger.Request()), 10.0)))
        elif words[0] == 'sleep':
            time.sleep(float(words[1]))
        else:
            pytest.fail(f'unexpected README command {line!r}')
    (_, started_at, start), (_, stopped_at, stop) = answers
    assert start.success and start.message.startswith('started to [0.3, 0.0] m')
    assert 'duration=5' in start.message
    assert stop.success and stop.message.startswith('stopping in'), stop.message

    # Terminal 2 saw the movement: moving samples after the start (2 s at 100 Hz until
    # the stop, which said it was still moving). Counted over what arrives (a bounded
    # wait), not over a wall-clock window: a loaded machine delays delivery. 100 of
    # the 200 grid instants: only a cumulative stall of a second falls short.
    def moving():
        return [msg for _, msg in proc.velocities[started_at:]
                if msg.linear.x != 0.0 or msg.linear.y != 0.0]

    assert wait_until(lambda: len(moving()) >= 100, timeout=10.0), len(moving())
    window = [m for _, m in proc.velocities[started_at:stopped_at]
              if m.linear.x != 0.0 or m.linear.y != 0.0]
    print(f'\n[minjerk] README sequence: {len(moving())} moving samples received, '
          f'{len(window)} of them before the stop call')

    # The prose: "[0.3, 0]" arrives as a string and is refused with the fix; "[]" works.
    request = SetParameters.Request(parameters=[
        ParameterMsg(name='goal', value=_ros2cli_value('[0.3, 0]')),
        ParameterMsg(name='via_points', value=_ros2cli_value('[]'))])
    goal, via = call_future(set_client.call_async(request), 10.0).results
    assert not goal.successful and 'e.g. [0.3, 0.0]' in goal.reason, goal.reason
    assert via.successful, via.reason

    # The atomic call to a 3-D goal, once the stop has come to rest.
    words = shlex.split(atomic.replace('\\\n', ' '))
    assert words[:5] == ['ros2', 'service', 'call', '/minjerk/set_parameters_atomically',
                         'rcl_interfaces/srv/SetParametersAtomically']
    import yaml
    parameters = [ParameterMsg(name=item['name'], value=ParameterValue(**item['value']))
                  for item in yaml.safe_load(words[5])['parameters']]
    atomic_client = client.create_client(SetParametersAtomically,
                                         '/minjerk/set_parameters_atomically')
    assert atomic_client.wait_for_service(timeout_sec=10.0)
    assert wait_until(lambda: proc.velocities and proc.velocities[-1][1].linear.x == 0.0 and
                      proc.velocities[-1][1].linear.y == 0.0, timeout=10.0)
    result = call_future(atomic_client.call_async(
        SetParametersAtomically.Request(parameters=parameters)), 10.0).result
    assert result.successful, result.reason
