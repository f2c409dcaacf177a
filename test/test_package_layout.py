"""The package as colcon installs it: what ros2 run and get_package_share_directory need."""

import ast
import configparser
import json
import os
import subprocess
import sys

from catkin_pkg.package import parse_package
from conftest import PACKAGE, REPO
import pytest
import yaml

pytestmark = pytest.mark.timeout(300)

EXECUTABLES = ('minjerk_node', 'minjerk_plot', 'minjerk_record')
# Python modules the package may import, and the rosdep key that provides each.
ROSDEP_KEYS = {
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'diagnostic_msgs': 'diagnostic_msgs',
    'geometry_msgs': 'geometry_msgs',
    'matplotlib': 'python3-matplotlib',
    'nav_msgs': 'nav_msgs',
    'numpy': 'python3-numpy',
    'rcl_interfaces': 'rcl_interfaces',
    'rclpy': 'rclpy',
    'std_msgs': 'std_msgs',
    'std_srvs': 'std_srvs',
    'trajectory_msgs': 'trajectory_msgs',
    'yaml': 'python3-yaml',
}
# What the tests and benchmarks import beyond that, and its rosdep key.
TEST_ROSDEP_KEYS = {
    'ament_flake8': 'ament_flake8',
    'ament_pep257': 'ament_pep257',
    'catkin_pkg': 'python3-catkin-pkg',
    'hypothesis': 'python3-hypothesis',
    'mpmath': 'python3-mpmath',
    'pytest': 'python3-pytest',
    'rosgraph_msgs': 'rosgraph_msgs',
    'scipy': 'python3-scipy',
}


def test_installed_layout(installed):
    prefix = installed.prefix
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file()
    for name in EXECUTABLES:
        path = prefix / 'lib' / PACKAGE / name
        assert path.is_file() and os.access(path, os.X_OK), path
    share = prefix / 'share' / PACKAGE
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'minjerk.yaml').read_text() == \
        (REPO / 'config' / 'minjerk.yaml').read_text()


def test_ament_index_finds_package_and_executables(installed):
    # What `ros2 run minjerk_ros minjerk_node` does: prefix from the ament index,
    # then the executables in <prefix>/lib/<package>.
    script = (
        'import json, os\n'
        'from ament_index_python.packages import get_package_prefix, '
        'get_package_share_directory\n'
        f'prefix = get_package_prefix({PACKAGE!r})\n'
        f'lib = os.path.join(prefix, "lib", {PACKAGE!r})\n'
        'print(json.dumps({"prefix": prefix, '
        f'"share": get_package_share_directory({PACKAGE!r}), '
        '"executables": sorted(n for n in os.listdir(lib) '
        'if os.access(os.path.join(lib, n), os.X_OK))}))\n')
    result = subprocess.run([sys.executable, '-c', script], env=installed.env,
                            capture_output=True, text=True, timeout=60, cwd=installed.workspace)
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout.strip().splitlines()[-1])
    assert found['prefix'] == str(installed.prefix)
    assert found['share'] == str(installed.prefix / 'share' / PACKAGE)
    assert set(EXECUTABLES) <= set(found['executables'])


def test_installed_executable_starts_and_reports_bad_config(installed):
    # The console script imports the installed copy; a bad parameter is a clear
    # one-line error and exit status 1, without a traceback.
    node = installed.prefix / 'lib' / PACKAGE / 'minjerk_node'
    result = subprocess.run(
        [str(node), '--ros-args', '-p', 'duration:=-1.0'], env=installed.env,
        capture_output=True, text=True, timeout=60, cwd=installed.workspace)
    assert result.returncode == 1
    assert 'duration' in result.stderr and 'Traceback' not in result.stderr


def _third_party_imports(paths):
    """Return the top-level modules outside the standard library that ``paths`` import."""
    imported = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                imported.add(node.module.split('.')[0])
    return imported - set(sys.stdlib_module_names) - {PACKAGE}


def test_package_xml_declares_every_dependency():
    package = parse_package(str(REPO / 'package.xml'))
    assert package.package_format == 3
    assert package.name == PACKAGE
    assert [e.content for e in package.exports if e.tagname == 'build_type'] == \
        ['ament_python']
    exec_depends = {d.name for d in package.exec_depends}
    test_depends = {d.name for d in package.test_depends}
    third_party = _third_party_imports((REPO / PACKAGE).glob('*.py'))
    unknown = third_party - set(ROSDEP_KEYS)
    assert not unknown, f'imports without a known rosdep key: {sorted(unknown)}'
    missing = {ROSDEP_KEYS[m] for m in third_party} - exec_depends
    assert not missing, f'package.xml lacks <exec_depend> for {sorted(missing)}'
    for key in ('rclpy', 'geometry_msgs', 'nav_msgs', 'std_srvs', 'rcl_interfaces',
                'python3-numpy', 'python3-matplotlib'):
        assert key in exec_depends, key
    for key in ('ament_flake8', 'ament_pep257', 'python3-pytest'):
        assert key in test_depends, key


def test_package_xml_declares_what_the_tests_and_benchmarks_import():
    package = parse_package(str(REPO / 'package.xml'))
    depends = {d.name for d in package.exec_depends} | {d.name for d in package.test_depends}
    local = {path.stem for path in (REPO / 'test').glob('*.py')}
    paths = list((REPO / 'test').glob('*.py')) + list((REPO / 'benchmarks').glob('*.py'))
    third_party = _third_party_imports(paths) - local
    keys = {**ROSDEP_KEYS, **TEST_ROSDEP_KEYS}
    unknown = third_party - set(keys)
    assert not unknown, f'test imports without a known rosdep key: {sorted(unknown)}'
    missing = {keys[m] for m in third_party} - depends
    assert not missing, f'package.xml lacks <test_depend> for {sorted(missing)}'
    # pytest.mark.timeout (setup.cfg's timeout too) is the pytest-timeout plugin.
    assert 'python3-pytest-timeout' in depends
    assert 'python3-pytest-xdist' in depends  # make test's -n


def test_license_file_is_the_license_package_xml_names():
    package = parse_package(str(REPO / 'package.xml'))
    assert [str(name) for name in package.licenses] == ['Apache-2.0']
    text = (REPO / 'LICENSE').read_text()
    assert text.split()[:5] == ['Apache', 'License', 'Version', '2.0,', 'January']
    # The full text: the terms (sections 1 to 9) and the appendix, not only a notice.
    assert '9. Accepting Warranty or Additional Liability.' in text
    assert 'END OF TERMS AND CONDITIONS' in text
    assert 'APPENDIX: How to apply the Apache License to your work.' in text


def test_setup_files():
    config = configparser.ConfigParser()
    config.read(REPO / 'setup.cfg')
    assert config['develop']['script_dir'] == '$base/lib/minjerk_ros'
    assert config['install']['install_scripts'] == '$base/lib/minjerk_ros'
    setup = (REPO / 'setup.py').read_text()
    for name in EXECUTABLES:
        assert f"'{name} = minjerk_ros." in setup, name


def test_params_file_is_under_the_node_name():
    with open(REPO / 'config' / 'minjerk.yaml') as stream:
        config = yaml.safe_load(stream)
    # '/**': applies to the node under any name and in any namespace (test_namespaces.py).
    assert list(config) == ['/**']
    assert set(config['/**']) == {'ros__parameters'}


# Floors: a part imports only from the floors below it (ARCHITECTURE: planning core
# and trajectory.py, then the movement logic, then the ROS adapters, then the tools).
FLOORS = {'planning': 1, 'motion': 2, 'ros': 3, 'tools': 4}
ROS_FREE = ('planning', 'motion')


def _part(module):
    """Return the part of ``minjerk_ros`` a module belongs to ('planning' at the top level)."""
    parts = module.split('.')
    return parts[1] if len(parts) > 2 and parts[1] in FLOORS else 'planning'


def _package_imports():
    """Yield (module, imported module) for every minjerk_ros import in the package."""
    root = REPO / PACKAGE
    for path in sorted(root.rglob('*.py')):
        module = '.'.join(path.relative_to(REPO).with_suffix('').parts)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and \
                    node.module.startswith(PACKAGE):
                names = [f'{node.module}.{a.name}' for a in node.names]
                yield module, node.module, names
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    yield module, alias.name, []


def test_every_part_imports_only_from_the_floors_below():
    upward = []
    for module, imported, names in _package_imports():
        if not imported.startswith(PACKAGE):
            continue
        targets = [imported] if imported != PACKAGE else names
        for target in targets:
            part = target.split('.')[1] if target.count('.') >= 1 else ''
            floor = FLOORS.get(part, 1) if target != PACKAGE else 1
            if floor > FLOORS[_part(module)]:
                upward.append(f'{module} imports {target}')
    assert not upward, upward


def test_the_ros_free_parts_import_and_run_without_rclpy():
    # rclpy and every ROS message package made unimportable: the core and the
    # movement logic still import, and plan a movement.
    modules = sorted(
        '.'.join(path.relative_to(REPO).with_suffix('').parts)
        for path in (REPO / PACKAGE).rglob('*.py')
        if _part('.'.join(path.relative_to(REPO).with_suffix('').parts)) in ROS_FREE)
    code = (
        'import importlib, sys\n'
        'class Block:\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        '        if name.split(".")[0] in {"rclpy", "rcl_interfaces", "geometry_msgs",\n'
        '                "trajectory_msgs", "std_srvs", "nav_msgs", "builtin_interfaces",\n'
        '                "diagnostic_msgs", "std_msgs"}:\n'
        '            raise ImportError("blocked: " + name)\n'
        'sys.meta_path.insert(0, Block())\n'
        f'for name in {modules!r}:\n'
        '    importlib.import_module(name)\n'
        'from minjerk_ros.trajectory import plan\n'
        'print(plan([0.0], [1.0], 1.0).duration)\n')
    result = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '1.0'
    assert len(modules) > 10, modules
