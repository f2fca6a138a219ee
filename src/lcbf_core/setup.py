from setuptools import find_packages, setup

package_name = 'lcbf_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['certificates.json']},     # the shipped certificates of b (make certificates)
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml'],
    zip_safe=True,
    maintainer='lcbf developers',
    maintainer_email='dev@lcbf.example.com',
    description='Lyapunov-based CBF safety filter core (no ROS import).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': ['lcbf-sim = lcbf_core.cli:main', 'lcbf-check = lcbf_core.certificates:main']},
)
