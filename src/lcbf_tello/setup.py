from setuptools import find_packages, setup

package_name = 'lcbf_tello'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'djitellopy'],
    zip_safe=True,
    maintainer='lcbf developers',
    maintainer_email='dev@lcbf.example.com',
    description='Tello / Robomaster TT bridge for the Lyapunov-CBF safety filter, and a Tello emulator.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': [
        'tello_bridge = lcbf_tello.bridge:main',
        'tello_emulator = lcbf_tello.emulator:main',
        'demo = lcbf_tello.demo:main',
        'demo_swarm = lcbf_tello.swarm_demo:main',
    ]},
)
