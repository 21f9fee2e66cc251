from setuptools import find_packages, setup

package_name = 'atrv_testing'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ATRV door-opener team',
    maintainer_email='robotics@example.com',
    description='Test support: independent MCAP readers (a recorded trial read back by mcap-ros2 and rosbags) and the hypothesis profiles of the suite.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
