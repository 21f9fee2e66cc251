from setuptools import find_packages, setup

package_name = 'atrv_recorder'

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
    description='Robot-side trial recorder: one MCAP bag per door-opening trial.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'trial_recorder = atrv_recorder.recorder_node:main',
        ],
    },
)
