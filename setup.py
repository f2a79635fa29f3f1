"""ament_python package set-up for furuta_ros (also installable with pip from PyPI wheels)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'furuta_ros'


def _files(pattern):
    return sorted(path for path in glob(pattern) if os.path.isfile(path))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    package_data={package_name: ['py.typed']},  # PEP 561: the package's type hints
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _files('config/*.yaml')),
        ('share/' + package_name + '/config/dds', _files('config/dds/*')),
        ('share/' + package_name + '/launch', _files('launch/*.py')),
    ],
    # Runtime dependencies are rosdep keys in package.xml on a ROS install and
    # requirements.txt in a virtual environment; listing them here would make
    # setuptools' console-script wrappers fail on distro-packaged modules.
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='furuta_ros maintainers',
    maintainer_email='maintainers@users.noreply.furutaros.example',
    description='Dual adaptive neural-network control of a Furuta pendulum, on ROS 2 Jazzy.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'furuta-ros = furuta_ros.cli:main',
            'plant_simulator = furuta_ros.nodes.plant_simulator:main',
            'controller = furuta_ros.nodes.controller:main',
            'disturbance_injector = furuta_ros.nodes.disturbance_injector:main',
            'recorder = furuta_ros.nodes.recorder:main',
            'replayer = furuta_ros.nodes.replayer:main',
            'hardware_driver = furuta_ros.nodes.hardware_driver:main',
            'fake_device = furuta_ros.nodes.fake_device:main',
            'arm_reference = furuta_ros.nodes.arm_reference:main',
            'container = furuta_ros.nodes.container:main',
        ],
    },
)
