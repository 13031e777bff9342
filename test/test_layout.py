"""The package layout is the architecture (docs/architecture.md §1): folders are layers."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHELL = ROOT / 'blimp_learning' / 'ros'
MAX_LINES, MAX_ROOT_MODULES = 400, 8


def sources(package: str) -> list:
    return sorted((ROOT / package).rglob('*.py'))


def imported(path: Path) -> set:
    """Dotted names of every module ``path`` imports (absolute imports, at any depth)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module)
    return names


def is_ros(name: str) -> bool:
    top = name.split('.')[0]
    return top in ('rclpy', 'rosidl_runtime_py') or top.endswith(('_msgs', '_interfaces'))


def test_every_module_that_imports_ros_lives_in_the_shell():
    outside = [str(p.relative_to(ROOT)) for p in sources('blimp_learning') + sources('blimp_sim')
               if any(map(is_ros, imported(p))) and SHELL not in p.parents]
    assert outside == []
    assert any(any(map(is_ros, imported(p))) for p in SHELL.glob('*.py'))   # the check can see them


def test_the_physics_imports_nothing_of_the_learning_package():
    offenders = [str(p.relative_to(ROOT)) for p in sources('blimp_sim')
                 if any(n.split('.')[0] == 'blimp_learning' for n in imported(p))]
    assert offenders == []


def test_modules_are_short_and_the_package_root_is_small():
    long = {str(p.relative_to(ROOT)): n for p in sources('blimp_learning') + sources('blimp_sim')
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}
    root = sorted(p.name for p in (ROOT / 'blimp_learning').glob('*.py'))
    assert len(root) <= MAX_ROOT_MODULES, root
