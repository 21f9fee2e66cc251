from setuptools import find_packages, setup

package_name = 'door_opening_behavior'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='ATRV door-opener team',
    maintainer_email='robotics@example.com',
    description='Runtime door-opening behaviour: kinematics, planner, door estimate, approach, the trial sequencer and the door_opener node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'door_opener = door_opening_behavior.door_opener_node:main',
        ],
    },
)
