"""ament_python package blimp_learning: the Python packages blimp_learning and blimp_sim."""
from pathlib import Path

from setuptools import find_packages, setup

package_name = 'blimp_learning'


def share_tree(folder):
    """data_files entries that install every file under ``folder`` to share/<package>/<folder>."""
    entries = {}
    for path in sorted(Path(folder).rglob('*')):
        if path.is_file():
            entries.setdefault(str(Path('share', package_name, path.parent)), []).append(str(path))
    return list(entries.items())


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'LICENSE', 'README.md']),
        # Found at run time through the ament index (blimp_learning/share.py).
        *share_tree('config'), *share_tree('bags/samples'), *share_tree('docs'),
    ],
    # ROS (rclpy, messages) comes from apt on a robot or requirements-ros.txt here;
    # the pure-Python pins live in requirements.txt.
    install_requires=['setuptools', 'numpy', 'scipy', 'control', 'matplotlib',
                      'mcap', 'mcap-ros2-support', 'rosbags', 'PyYAML', 'threadpoolctl'],
    # foxglove: `blimp demo --foxglove` (requirements-foxglove.txt); cluster: `blimp experiment ... --backend
    # dask` (requirements-cluster.txt).
    extras_require={'test': ['pytest'], 'foxglove': ['foxglove-sdk'], 'cluster': ['dask', 'distributed']},
    zip_safe=True,
    maintainer='blimp_learning developers',
    maintainer_email='dev@blimp-learning.invalid',
    description='Online multi-task GP learning of a blimp\'s vertical dynamics: '
                'sim, learner, LQR controller, recorder.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'blimp_sim_node = blimp_learning.ros.sim_node:main',
        'blimp_learner_node = blimp_learning.ros.learner_node:main',
        'blimp_controller_node = blimp_learning.ros.controller_node:main',
        'blimp_recorder_node = blimp_learning.ros.recorder_node:main',
        'blimp = blimp_learning.apps.cli:main',
    ]},
)
