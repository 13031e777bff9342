"""Where the package's data lives: config/, bags/samples/ and docs/ (no rclpy).

An installed package (colcon, or ``pip install .``) has them in its share directory,
``<prefix>/share/blimp_learning``, found through the ament index. An editable install
(``pip install -e .``, the ``.venv`` of ``make venv``) installs no data files, so the source
tree beside the code is the fallback.
"""
from pathlib import Path

PACKAGE = 'blimp_learning'
SOURCE_TREE = Path(__file__).resolve().parents[1]


def share_dir() -> Path:
    """The package's share directory if the ament index knows one with config/, else the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return SOURCE_TREE
    try:
        share = Path(get_package_share_directory(PACKAGE, print_warning=False))
    except (PackageNotFoundError, OSError):   # OSError: AMENT_PREFIX_PATH is not set
        return SOURCE_TREE
    return share if (share / 'config').is_dir() else SOURCE_TREE


def config_dir() -> Path:
    """The node YAML files (``sim.yaml``, ``learner.yaml``, ...)."""
    return share_dir() / 'config'


def samples_dir() -> Path:
    """The sample bags (``sim_ig``, ``sim_random``)."""
    return share_dir() / 'bags' / 'samples'


def docs_dir() -> Path:
    """The contracts and results (``driver_contract.md``, ``results/``)."""
    return share_dir() / 'docs'
