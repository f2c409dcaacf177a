"""The numbers the README shows are the ones the code computes."""

from pathlib import Path
import re

from minjerk_ros.trajectory import plan
import pytest

README = Path(__file__).resolve().parents[1] / 'README.md'
ROW = re.compile(r'^\| (\d) \(Figs?\. [^|]*\) \| \(([^)]*)\) \| \(([^)]*)\) \| (\S+) \| '
                 r'(\S+) \| (\S+) \| (\S+) \|$')


def _rows():
    return [ROW.match(line).groups() for line in README.read_text().splitlines()
            if ROW.match(line)]


def test_readme_lists_the_four_curved_examples():
    assert [row[0] for row in _rows()] == ['1', '2', '3', '4']


@pytest.mark.parametrize('row', _rows(), ids=lambda row: f'example {row[0]}')
def test_readme_tau1_table_matches_plan(row):
    _, goal, via, duration, chapter, computed, passage = row
    goal = [float(v) for v in goal.split(',')]
    via = [float(v) for v in via.split(',')]
    traj = plan([0.0, 0.0], goal, float(duration), [via])
    tau1 = traj.via_times[0] / float(duration)
    assert f'{tau1:.{len(computed.split(".")[1])}f}' == computed
    assert f'{traj.via_times[0]:.{len(passage.split(".")[1])}f}' == passage
    # The chapter's printed value, to its own digits.
    assert f'{tau1:.{len(chapter.split(".")[1])}f}' == chapter
