"""ament_python package cob_icm_controller (works with colcon and with plain pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'cob_icm_controller'

# The ROS 2 Jazzy Python stack from PyPI, for a venv without a ROS install
# (`pip install '.[ros]'`). In a sourced Jazzy workspace these come from the distribution.
ROS_WHEELS = [
    'ros-jazzy-rclpy==7.1.6',
    'ros-jazzy-common-interfaces==5.3.6',
    'ros-jazzy-rmw-fastrtps-cpp==8.4.3',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml'))),
        (f'share/{PACKAGE}/urdf', sorted(glob('urdf/*.urdf'))),
        (f'share/{PACKAGE}/launch', sorted(glob('launch/*.launch.py'))),
        (f'share/{PACKAGE}/foxglove', sorted(glob('foxglove/*.json'))),
    ],
    python_requires='>=3.10',
    install_requires=['setuptools', 'numpy', 'PyYAML', 'mcap>=1.1', 'matplotlib',
                      # the live view (foxglove_view, cob-icm demo --foxglove)
                      'foxglove-sdk'],
    extras_require={
        'ros': ROS_WHEELS,
        'test': ['pytest>=8', 'hypothesis>=6.100', 'rosbags>=0.10', 'mcap-ros2-support>=0.5',
                 # two test workers (pytest.ini); the wall-clock tests share one of them
                 'pytest-xdist>=3.5',
                 # test/test_lint.py, configured in ruff.toml
                 'ruff>=0.6',
                 'websockets',  # a real WebSocket client for the live-view test
                 # test/ros/test_colcon.py: colcon-build the package the way a Jazzy
                 # workspace does and find its executables through the ament index
                 'colcon-core', 'colcon-ros', 'colcon-python-setup-py', 'colcon-bash',
                 'colcon-library-path', 'ros-jazzy-ament-package'],
    },
    zip_safe=True,
    maintainer='cob_icm_controller developers',
    maintainer_email='cob-icm@example.invalid',
    description='ICM-based, singularity-avoiding velocity controller for pseudo-'
                'omnidirectional bases (Care-O-bot 3), with fake hardware, teleop and bags.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            f'icm_controller = {PACKAGE}.ros.controller_node:main',
            f'fake_base = {PACKAGE}.ros.fake_base_node:main',
            f'teleop_keyboard = {PACKAGE}.ros.teleop_keyboard:main',
            f'teleop_joy = {PACKAGE}.ros.teleop_joy:main',
            f'scenario_player = {PACKAGE}.ros.scenario_player:main',
            f'foxglove_view = {PACKAGE}.ros.live_view:main',
            f'cob-icm = {PACKAGE}.cli:main',
        ],
    },
)
