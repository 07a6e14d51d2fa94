"""ament_python package definition for wethair_ros."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'wethair_ros'

setup(
    name=package_name,
    version='0.1.0',
    # The runtime only: wethair_ros.tools (benchmark, baselines, demo, soak, generators) runs from
    # a checkout (make venv's editable install finds it there) and is not installed on a robot.
    packages=find_packages(exclude=['test', 'wethair_ros.tools', 'wethair_ros.tools.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    # Tested ranges; Rerun's Python API changes between minor versions, so it is pinned tightly.
    install_requires=[
        'setuptools',
        'numpy>=1.26,<2.5',
        'numba>=0.60,<0.69',
        'rerun-sdk>=0.41,<0.42',
    ],
    extras_require={
        # PyPI wheels of ROS 2 Jazzy. Leave this extra out on a real Jazzy install, where
        # rclpy and the message packages come from the system.
        'ros': [
            'ros-jazzy-rclpy[fastrtps]>=7.1,<7.2',
            'ros-jazzy-common-interfaces>=5.3,<5.4',
        ],
        # USD grooms (groom.kind usd): Pixar's USD, imported only when a USD file is read.
        'usd': ['usd-core>=26.11,<27'],
        # Intel TBB (x86-64 wheels only), which numba then prefers to OpenMP: its threads steal
        # work, so a parallel pass goes on without a thread the OS has descheduled: steps
        # 0.8-0.98x as long on shared cores, for 1.02-1.27x the CPU time (docs/design.md).
        'tbb': ['tbb>=2022.3,<2023'],
        'test': [
            'usd-core>=26.11,<27',
            'pytest>=8,<10',
            'pyyaml>=6,<7',
            'flake8>=7,<8',
            'pydocstyle>=6.3,<7',
            'matplotlib>=3.8,<4',
            'colcon-common-extensions>=0.3,<0.4',
            'colcon-ros>=0.5,<0.6',
        ],
    },
    zip_safe=True,
    maintainer='wethair_ros maintainers',
    maintainer_email='maintainers@wethair-ros.org',
    description='Real-time wet hair simulation (DFTL + cohesion + adaptive sampling) for ROS 2.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'wethair_node = wethair_ros.node:main',
            'wethair_pose_player = wethair_ros.pose_player:main',
        ],
    },
)
