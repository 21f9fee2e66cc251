from glob import glob

from setuptools import find_packages, setup

package_name = 'atrv_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/urdf', glob('urdf/*.xacro')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ATRV door-opener team',
    maintainer_email='robotics@example.com',
    description='Robot description of the ATRV door opener: a xacro of the base and the arm, its lengths from robot.yaml and its joint limits from the arm driver.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'robot_description = atrv_description.urdf:main',
        ],
    },
)
