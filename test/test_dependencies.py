"""Declared dependencies match the imports: package.xml for rosdep, requirements*.txt for pip.

`rosdep install --from-paths src` on a robot installs what package.xml declares; what has no
rosdep key is pinned in requirements.txt (runtime) or requirements-dev.txt (tests) and named in
a package.xml comment. An import nobody declared, or a declaration nothing imports, fails here.
"""
import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OWN = {'blimp_learning', 'blimp_sim'}

#: import name -> rosdep key (ROS packages are their own key), or 'pip:<requirement>' without one.
DEPENDENCY = {
    'rclpy': 'rclpy', 'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces', 'std_msgs': 'std_msgs', 'nav_msgs': 'nav_msgs',
    'geometry_msgs': 'geometry_msgs',
    'diagnostic_msgs': 'diagnostic_msgs', 'rosgraph_msgs': 'rosgraph_msgs', 'sensor_msgs': 'sensor_msgs',
    'rcl_interfaces': 'rcl_interfaces', 'domain_coordinator': 'domain_coordinator',
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'matplotlib': 'python3-matplotlib',
    'yaml': 'python3-yaml', 'pytest': 'python3-pytest', 'catkin_pkg': 'python3-catkin-pkg',
    'sklearn': 'python3-sklearn',
    'control': 'pip:control', 'mcap': 'pip:mcap', 'rosbags': 'pip:rosbags',
    'threadpoolctl': 'pip:threadpoolctl', 'mcap_ros2': 'pip:mcap-ros2-support', 'osqp': 'pip:osqp',
    'websockets': 'pip:websockets',
}
#: Optional runtime imports (a setup.py extra; imported only where that feature is used):
#: import name -> (extra, requirement, the requirements file that pins it).
OPTIONAL = {'dask': ('cluster', 'distributed', 'requirements-cluster.txt'),
            'foxglove': ('foxglove', 'foxglove-sdk', 'requirements-foxglove.txt')}
#: Used by the tests without an import: the pytest.ini timeout, the lint test, test_colcon.py.
TEST_TOOLS = {'python3-pytest-timeout': 'timeout =', 'pip:ruff': "'ruff'",
              'pip:colcon-common-extensions': 'colcon'}


def third_party_imports(folder: Path) -> set:
    """Top-level names imported by the .py files under ``folder`` that are neither stdlib nor ours."""
    names = set()
    local = {p.stem for p in folder.glob('*.py')}          # test helpers import each other
    for path in folder.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split('.')[0])
    return names - set(sys.stdlib_module_names) - OWN - local


def declared(kind: str) -> set:
    from catkin_pkg.package import parse_package
    return {d.name for d in getattr(parse_package(str(ROOT / 'package.xml')), kind)}


def pinned(requirements: str) -> set:
    """Requirement names pinned with == in a requirements file and the files it includes."""
    names = set()
    for line in (ROOT / requirements).read_text().splitlines():
        line = line.split('#')[0].strip()
        if line.startswith('-r '):
            names |= pinned(line[3:].strip())
        elif '==' in line:
            names.add(line.split('==')[0].strip().lower())
    return names


def check(imports: set, keys: set, requirements: str, also_used: set = frozenset()) -> None:
    unknown = imports - set(DEPENDENCY)
    assert not unknown, f'imports missing from DEPENDENCY (and maybe package.xml): {sorted(unknown)}'
    needed = {DEPENDENCY[name] for name in imports}
    rosdep = {k for k in needed if not k.startswith('pip:')}
    assert rosdep <= keys, f'imported, not declared in package.xml: {sorted(rosdep - keys)}'
    pip = {k[4:] for k in needed | also_used if k.startswith('pip:')}
    assert pip <= pinned(requirements), f'no pin in {requirements}: {sorted(pip - pinned(requirements))}'
    comments = ' '.join(re.findall(r'<!--(.*?)-->', (ROOT / 'package.xml').read_text(), re.S))
    assert all(re.search(rf'\b{re.escape(name)}\b', comments) for name in pip), 'say why each is pip-only'


def test_runtime_imports_are_exactly_the_exec_depends():
    imports = third_party_imports(ROOT / 'blimp_learning') | third_party_imports(ROOT / 'blimp_sim')
    imports -= set(OPTIONAL)
    exec_depends = declared('exec_depends')
    check(imports, exec_depends, 'requirements.txt')
    unused = exec_depends - {DEPENDENCY[name] for name in imports}
    assert not unused, f'declared in package.xml, imported nowhere: {sorted(unused)}'


def test_optional_imports_are_an_extra_pinned_in_their_requirements_file():
    imports = third_party_imports(ROOT / 'blimp_learning') & set(OPTIONAL)
    assert imports == set(OPTIONAL), f'optional dependencies nothing imports: {set(OPTIONAL) - imports}'
    setup = ast.parse((ROOT / 'setup.py').read_text())
    extras = next(ast.literal_eval(k.value) for n in ast.walk(setup) if isinstance(n, ast.Call)
                  for k in n.keywords if k.arg == 'extras_require')
    comments = ' '.join(re.findall(r'<!--(.*?)-->', (ROOT / 'package.xml').read_text(), re.S))
    for name, (extra, requirement, requirements) in OPTIONAL.items():
        assert requirement in extras.get(extra, ()), f'{requirement} missing from extras_require[{extra!r}]'
        assert requirement in pinned(requirements), f'{requirement}: no pin in {requirements}'
        assert re.search(rf'\b{name}\b', comments), f'package.xml: say why {name} is pip-only'
    for _, _, requirements in OPTIONAL.values():
        assert requirements in (ROOT / 'requirements-dev.txt').read_text(), \
            'the tests run the optional features: requirements-dev.txt includes their pins'


def test_test_imports_are_declared_and_every_test_depend_is_used():
    imports = third_party_imports(ROOT / 'test') - set(OPTIONAL)
    runtime = {DEPENDENCY[name] for name in third_party_imports(ROOT / 'blimp_learning') - set(OPTIONAL)}
    test_depends = declared('test_depends')
    check(imports, test_depends | declared('exec_depends'), 'requirements-dev.txt', set(TEST_TOOLS))
    text = (ROOT / 'pytest.ini').read_text() + ''.join(p.read_text() for p in (ROOT / 'test').glob('*.py'))
    for key, usage in TEST_TOOLS.items():
        assert usage in text, (key, usage)
    used = {DEPENDENCY[name] for name in imports} | set(TEST_TOOLS)
    assert not test_depends - used, f'test_depend nothing uses: {sorted(test_depends - used)}'
    assert not test_depends & runtime, 'a runtime dependency is an exec_depend, not a test_depend'
