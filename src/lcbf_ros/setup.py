import glob
import os

from setuptools import find_packages, setup

package_name = 'lcbf_ros'
# The workspace's config/ is the source of the parameter files and maps; they install into
# share/lcbf_ros/config/, where `ros2 pkg prefix --share lcbf_ros` finds them.
CONFIG = os.path.join('..', '..', 'config')

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob.glob(os.path.join(CONFIG, '*.yaml')))),
        ('share/' + package_name + '/config/maps', sorted(glob.glob(os.path.join(CONFIG, 'maps', '*.yaml')))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='lcbf developers',
    maintainer_email='dev@lcbf.example.com',
    description='ROS 2 nodes of the Lyapunov-CBF safety filter.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': [
        'map_server = lcbf_ros.map_server:main',
        'planner = lcbf_ros.planner_node:main',
        'safety_filter = lcbf_ros.safety_filter_node:main',
        'sim_plant = lcbf_ros.sim_plant:main',
        'demo = lcbf_ros.demo:main',
        'demo_swarm = lcbf_ros.swarm_demo:main',
    ]},
)
