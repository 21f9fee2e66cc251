from setuptools import find_packages, setup

package_name = 'atrv_sim'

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
    description='MuJoCo world of the ATRV door opener and device emulators speaking rFLEX, PowerCube-over-SLCAN and StandardFirmata on pseudo-terminals.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_world = atrv_sim.node:main',
            'rflex_emulator = atrv_sim.rflex_emulator_main:main',
            'arm_emulator = atrv_sim.arm_emulator_main:main',
        ],
    },
)
