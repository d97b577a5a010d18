from glob import glob

from setuptools import find_packages, setup

package_name = 'exo4_control'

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
    description='exo4 impedance + null-space planner and DOB-DLTC current loop.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'planner = exo4_control.planner_node:main',
            'current_loop = exo4_control.current_loop_node:main',
        ],
        # Chainable controllers drive_io can host in its own thread (its `controllers`).
        'exo4.controllers': [
            'planner = exo4_control.planner_plugin:make_planner',
            'current_loop = exo4_control.current_loop_plugin:make_current_loop',
        ],
    },
)
