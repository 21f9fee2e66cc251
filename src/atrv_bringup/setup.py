from glob import glob

from setuptools import find_packages, setup

package_name = 'atrv_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ATRV door-opener team',
    maintainer_email='robotics@example.com',
    description='Bring-up of the ATRV door opener: params files, bring-up description, launch files, lifecycle manager, trial watchdog.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'lifecycle_manager = atrv_bringup.lifecycle_manager_node:main',
            'trial_watchdog = atrv_bringup.trial_watchdog_node:main',
        ],
    },
)
