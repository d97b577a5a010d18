from glob import glob

from setuptools import find_packages, setup

package_name = 'exo4_drivers'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/eds', glob('config/eds/*.eds')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='exo4 developers',
    maintainer_email='dev@exo4.invalid',
    description='exo4 drive I/O, support force sensing, trial recorder.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'drive_io = exo4_drivers.drive_io_node:main',
            'support_sensing = exo4_drivers.support_sensing_node:main',
            'trial_recorder = exo4_drivers.recorder_node:main',
        ],
        # Chainable controllers drive_io can host in its own thread (its `controllers`).
        'exo4.controllers': [
            'support_sensing = exo4_drivers.support_sensing_plugin:make_support_sensing',
        ],
    },
)
