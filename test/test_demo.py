"""`make demo`'s script against the installed node: it drives the node through MinJerkClient."""

import subprocess
import sys

from conftest import REPO
import pytest

pytestmark = pytest.mark.timeout(180)


def test_demo_runs_through_the_client(installed, tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'minjerk_ros.tools.demo', '--output', str(tmp_path)],
        env=installed.env, cwd=REPO, capture_output=True, text=True, timeout=150)
    output = result.stdout + result.stderr
    print(result.stdout)
    assert result.returncode == 0, output
    assert 'all checks passed' in result.stdout, output
    # tau1 comes from ~/plan (the node's plan), printed by the demo, not solved by it.
    assert 'from ~/plan: tau1 = 0.5531' in result.stdout, output
    assert 'MinJerkClient.move' in result.stdout, output
    assert (tmp_path / 'demo_movement.png').is_file()
