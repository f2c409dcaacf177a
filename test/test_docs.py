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


# --- the README reads at a glance; the docs hold no history -------------------

DOCS = [README, README.parent / 'BENCHMARKS.md', *sorted((README.parent / 'docs').glob('*.md'))]
MAX_README_LINES = 300
MAX_CELL = 160
CELL_SPLIT = re.compile(r'(?<!\\)\|')


def _cells(line):
    return [cell.strip() for cell in CELL_SPLIT.split(line.strip())[1:-1]]


def _table_rows(text):
    return [line for line in text.splitlines() if line.startswith('|')]


def test_readme_is_at_most_300_lines():
    assert len(README.read_text().splitlines()) <= MAX_README_LINES


def test_readme_table_cells_are_short():
    long = [(len(cell), cell[:60]) for line in _table_rows(README.read_text())
            for cell in _cells(line) if len(cell) > MAX_CELL]
    assert not long, long


def test_readme_and_docs_links_point_to_files():
    missing = []
    for path in DOCS:
        for target in re.findall(r'\]\(([^)#\s]+)(?:#[^)]*)?\)', path.read_text()):
            if '://' in target:
                continue
            if not (path.parent / target).exists():
                missing.append((path.name, target))
    assert not missing, missing


# A commit id (7 to 40 hex digits with a letter and a digit) or a date.
HISTORY = re.compile(r'\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b|'
                     r'\b20\d\d-[01]\d-[0-3]\d\b')


@pytest.mark.parametrize('path', DOCS, ids=lambda path: path.name)
def test_docs_name_no_commits_or_dates(path):
    found = [(number, match.group(0)) for number, line in
             enumerate(path.read_text().splitlines(), 1) for match in HISTORY.finditer(line)]
    assert not found, found


def _shown(value):
    """Return a default as the README's table writes it (YAML-like)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, tuple):
        return '[' + ', '.join(repr(v) for v in value) + ']'
    return "''" if value == '' else str(value)


def test_readme_parameter_table_is_the_code():
    from minjerk_ros.motion.params import SPECS
    text = README.read_text()
    section = text[text.index('\n### Planner `/minjerk` parameters\n'):]
    section = section[:section.index('\n#', 1)]
    rows = [_cells(line) for line in _table_rows(section)[2:]]
    assert [row[0].strip('`') for row in rows] == list(SPECS)
    for name, _, default, meaning in rows:
        spec = SPECS[name.strip('`')]
        assert default.strip('`') == _shown(spec.default), name
        assert ('(read-only)' in meaning) == spec.read_only, name
