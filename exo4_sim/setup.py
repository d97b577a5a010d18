from glob import glob

from setuptools import find_packages, setup

package_name = 'exo4_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo4 developers',
    maintainer_email='dev@exo4.invalid',
    description='exo4 plant simulator, trials and experiment runner.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant = exo4_sim.plant_node:main',
            'can_rig = exo4_sim.can_rig.runner:main',
            'can_devices = exo4_sim.can_rig.devices_process:main',
            'exo4-experiment = exo4_sim.experiments.cli:main',
            'exo4-bringup = exo4_sim.bringup:main',
            'exo4-analyze = exo4_sim.analysis:main',
        ],
        # python-can opens `interface: exo4_udp` (canopen.yaml) through this group.
        'can.interface': [
            'exo4_udp = exo4_sim.can_rig.udp_bus:UdpBus',
        ],
    },
)
