"""The package's executables as the installed package exposes them.

colcon installs them in ``<prefix>/lib/blimp_learning`` (where ``ros2 run`` looks, found through
the ament index) and not on PATH; pip puts them in the environment's bin folder, which is on PATH
once the environment is activated and beside ``sys.executable`` either way.
"""
import shutil
import sys
from pathlib import Path

PACKAGE = 'blimp_learning'


def _ament_lib_dir():
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
        return Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE
    except (ImportError, PackageNotFoundError, OSError):   # OSError: AMENT_PREFIX_PATH is not set
        return None


def executable(name: str) -> str:
    """Path of the executable ``name``: ament index lib folder, then PATH, then beside sys.executable."""
    lib = _ament_lib_dir()
    if lib is not None and (lib / name).is_file():
        return str(lib / name)
    found = shutil.which(name)
    if found:
        return found
    beside = Path(sys.executable).parent / name
    if beside.is_file():
        return str(beside)
    raise FileNotFoundError(f'{name}: not in {lib or "the ament index"}, on PATH or in {beside.parent}')
