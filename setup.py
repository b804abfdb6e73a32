# Copyright 2026 ismc_controller contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Build script of the ismc_controller ament_python package."""

from glob import glob

from setuptools import find_packages
from setuptools import setup

package_name = 'ismc_controller'

setup(
    name=package_name,
    version='0.1.0',
    # Two import packages in one distribution: ismc_controller (with ismc_controller.bag)
    # and sim_plant.
    packages=find_packages(exclude=['test']),
    # The Fast DDS profile the run launcher gives its processes (launch/).
    package_data={'ismc_controller.ros': ['fastdds_profiles.xml', 'fastdds_localhost.xml']},
    data_files=[
        # The ament index marker: lets ament_index_python find share/ismc_controller.
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/specs', glob('config/specs/*.yaml')),
        ('share/' + package_name + '/sweeps', glob('config/sweeps/*.yaml')),
        ('share/' + package_name + '/config/fleets', glob('config/fleets/*.yaml')),
        ('share/' + package_name + '/config/paths', glob('config/paths/*.csv')
         + glob('config/paths/*.yaml')),
    ],
    # Runtime dependencies are declared in package.xml (rosdep) and pinned in
    # requirements.txt (pip); rclpy and the message packages have no PyPI name to put here.
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ismc_controller maintainers',
    maintainer_email='ismc_controller@users.noreply.github.com',
    description='Integral sliding mode trajectory-tracking controller for a unicycle robot.',
    license='Apache-2.0',
    extras_require={
        'test': [
            'pytest',
        ],
    },
    entry_points={
        'console_scripts': [
            'ismc_demo = ismc_controller.tools.demo:main',
            'reference_publisher = ismc_controller.ros.reference_node:main',
            'ismc_controller = ismc_controller.ros.controller_node:main',
            'sim_plant = sim_plant.ros.plant_node:main',
            'ismc_run = ismc_controller.tools.run:cli',
            'ismc_record = ismc_controller.ros.recorder_node:main',
            'ismc_play = ismc_controller.ros.player:main',
            'ismc_check = ismc_controller.bag.check.cli:main',
            'ismc_sweep = ismc_controller.tools.sweep:main',
            'ismc_foxglove = ismc_controller.ros.foxglove_bridge:main',
            'fault_relay = ismc_controller.ros.fault_relay:main',
            'link_relay = ismc_controller.ros.link_relay:main',
        ],
    },
)
