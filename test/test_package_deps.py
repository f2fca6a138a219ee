"""Every module a package imports is declared in its package.xml by its rosdep key (so `rosdep install
--from-paths src` installs it), and the workspace packages depend one way: core <- ros <- tello."""
import ast
import pathlib
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ('lcbf_core', 'lcbf_ros', 'lcbf_tello')
# Python module -> rosdep key (ros/rosdistro rosdep/python.yaml, or a ROS package of Jazzy).
KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
        'matplotlib': 'python3-matplotlib', 'mpl_toolkits': 'python3-matplotlib', 'proxsuite': 'proxsuite',
        'mcap': 'mcap-ros2-support',
        'mcap_ros2': 'mcap-ros2-support', 'pytest': 'python3-pytest', 'hypothesis': 'python3-hypothesis',
        'setuptools': 'python3-setuptools'}
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'ament_index_python', 'builtin_interfaces', 'rosgraph_msgs',
                'std_msgs', 'std_srvs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'visualization_msgs',
                'diagnostic_msgs'}
NO_KEY = {'djitellopy': 'pip install djitellopy'}      # no rosdep key: the README says how it installs
ALLOWED = {'lcbf_core': set(), 'lcbf_ros': {'lcbf_core'}, 'lcbf_tello': {'lcbf_core', 'lcbf_ros'}}


def imported_modules(files):
    modules = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                modules.add(node.module.split('.')[0])
    return modules - set(sys.stdlib_module_names)


def declared(package, tags):
    root = ET.parse(ROOT / 'src' / package / 'package.xml').getroot()
    return {e.text.strip() for tag in tags for e in root.iter(tag)}


def key_of(module):
    if module in KEYS:
        return KEYS[module]
    if module in ROS_PACKAGES or module in PACKAGES:
        return module
    raise AssertionError(f'{module}: no rosdep key known; add it to KEYS (ros/rosdistro rosdep/*.yaml)')


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_every_import(package):
    src = ROOT / 'src' / package
    build = imported_modules([src / 'setup.py'])
    code = imported_modules(sorted((src / package).glob('*.py'))) - {package}
    tests = imported_modules(sorted((src / 'test').glob('*.py'))) - {package} - code
    run_deps = declared(package, ('depend', 'exec_depend'))
    test_deps = run_deps | declared(package, ('test_depend',))
    missing = [f'<buildtool_depend>{key_of(m)}</buildtool_depend>' for m in sorted(build)
               if key_of(m) not in declared(package, ('depend', 'build_depend', 'buildtool_depend'))]
    missing += [f'<exec_depend>{key_of(m)}</exec_depend>' for m in sorted(code - set(NO_KEY))
                if key_of(m) not in run_deps]
    missing += [f'<test_depend>{key_of(m)}</test_depend>' for m in sorted(tests - set(NO_KEY))
                if key_of(m) not in test_deps]
    assert not missing, f'{package}/package.xml lacks {sorted(set(missing))}'
    readme = (ROOT / 'README.md').read_text()
    for module in sorted(code & set(NO_KEY)):
        assert NO_KEY[module] in readme, f'{module} has no rosdep key: the README must say how it installs'


@pytest.mark.parametrize('package', PACKAGES)
def test_workspace_packages_depend_one_way(package):
    src = ROOT / 'src' / package
    used = imported_modules(sorted((src / package).glob('*.py'))) & (set(PACKAGES) - {package})
    assert used <= ALLOWED[package], f'{package} imports {sorted(used - ALLOWED[package])}: the arrows run ' \
                                     f'lcbf_core <- lcbf_ros <- lcbf_tello'
    assert used <= declared(package, ('depend', 'exec_depend'))


def test_the_check_sees_a_missing_dependency(tmp_path):
    """The walk finds imports inside functions too, where a gap would otherwise hide."""
    module = tmp_path / 'm.py'
    module.write_text('def f():\n    import proxsuite\n    from scipy import linalg\n')
    assert imported_modules([module]) == {'proxsuite', 'scipy'}


def test_docker_image_installs_what_the_package_xml_files_declare():
    """No engine here to build it: at least it takes its dependencies from rosdep and the pins, and its
    context leaves out what a build leaves behind."""
    dockerfile = (ROOT / 'docker' / 'Dockerfile').read_text()
    assert 'rosdep install --from-paths src' in dockerfile
    pins = {line.split('==')[0] for line in (ROOT / 'requirements.txt').read_text().splitlines() if '==' in line}
    for module in NO_KEY:
        assert module in pins and f"'^{module}=='" in dockerfile, f'{module}: neither rosdep nor the image install it'
    ignored = (ROOT / '.dockerignore').read_text().split()
    assert {'.venv', 'build', 'install', 'log', 'out'} <= set(ignored)
