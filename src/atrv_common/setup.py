from setuptools import find_packages, setup

package_name = 'atrv_common'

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
    description='Plumbing shared by the packages: serial link base, typed parameter specs, diagnostics helpers, the reader of the robot and object profiles.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
