"""The colcon install space has every package, executable and interface, and two
processes can talk over amb_interfaces messages on a private ROS domain."""

import os
import sys
import textwrap
import time

import pytest

EXECUTABLES = {        # each package installs only its own executables (a module of its own behind each)
    'amb_plant': ['plant_node'],
    'amb_controller': ['controller_node', 'speed_estimator_node', 'root_locus_design'],
    'amb_balancing': ['recorder_node', 'analyze', 'balancing_node', 'balance_scenario', 'sensitivity_sweep',
                      'stiffness_identification', 'compare_suppression', 'speed_ramp', 'calibrate_rig', 'campaign',
                      'run_scenario'],
}
PACKAGES = ['amb_interfaces', *EXECUTABLES]


@pytest.mark.parametrize('pkg,exe', [(p, e) for p, es in EXECUTABLES.items() for e in es])
def test_executable_installed(install_dir, pkg, exe):
    path = install_dir / pkg / 'lib' / pkg / exe
    assert path.is_file(), f'{path} missing (run `make build`)'
    assert os.access(path, os.X_OK), f'{path} is not executable'
    first = path.read_text(errors='replace').splitlines()[0]
    assert first.startswith('#!') and 'python' in first, first


@pytest.mark.parametrize('pkg', PACKAGES)
def test_ament_index_marker(install_dir, pkg):
    marker = install_dir / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
    assert marker.exists(), marker
    assert (install_dir / pkg / 'share' / pkg / 'package.xml').exists()


def test_interfaces_installed(install_dir):
    share = install_dir / 'amb_interfaces' / 'share' / 'amb_interfaces'
    assert (share / 'msg' / 'Displacement.msg').exists()
    assert (share / 'srv' / 'AttachMass.srv').exists()


def test_env_sh_puts_executables_on_path(install_dir):
    # env.sh (sourced by `make test`) puts every install/<pkg>/lib/<pkg> on PATH.
    path = os.environ.get('PATH', '').split(os.pathsep)
    for pkg in EXECUTABLES:
        assert str(install_dir / pkg / 'lib' / pkg) in path, f'{pkg} lib dir not on PATH'
    assert os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'), 'env.sh not sourced?'


def test_interfaces_importable_in_process(install_dir):
    from amb_interfaces.msg import CurrentCommand, Displacement
    from amb_interfaces.srv import AttachMass

    msg = Displacement(step=3, x_sa_m=1e-6)
    assert msg.step == 3 and msg.x_sa_m == pytest.approx(1e-6)
    assert hasattr(CurrentCommand(), 'fault')
    assert AttachMass.Request is not None


PUBLISHER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from amb_interfaces.msg import Displacement
    rclpy.init()
    node = rclpy.create_node('smoke_pub')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    pub = node.create_publisher(Displacement, 'amb/smoke_displacement', qos)
    print('publisher up', flush=True)
    k = 0
    deadline = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < deadline:   # keep publishing until the test kills us
        k += 1
        pub.publish(Displacement(step=k, x_sa_m=1.25e-6, z_m=-2.0e-6))
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
''')


@pytest.mark.ros
def test_two_process_displacement_roundtrip(ros_env, ros_proc, proc_log):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from amb_interfaces.msg import Displacement

    pub = ros_proc([sys.executable, '-c', PUBLISHER, '20'])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    got = []
    try:
        node = rclpy.create_node('smoke_sub', context=ctx)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        node.create_subscription(Displacement, 'amb/smoke_displacement', got.append, qos)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 15.0
        while not got and time.monotonic() < deadline and pub.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert got, f'no Displacement received within 15 s; publisher log:\n{proc_log(pub)}'
    assert got[0].step >= 1
    assert got[0].x_sa_m == pytest.approx(1.25e-6) and got[0].z_m == pytest.approx(-2.0e-6)


@pytest.mark.ros
def test_domain_isolation_env(ros_env):
    assert 1 <= int(ros_env['ROS_DOMAIN_ID']) <= 200
    assert os.environ['ROS_DOMAIN_ID'] == ros_env['ROS_DOMAIN_ID']
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


@pytest.mark.parametrize('pkg,exe', [(p, e) for p, es in EXECUTABLES.items() for e in es])
def test_entry_point_resolves(install_dir, pkg, exe):
    """The console script's target module exists, imports and is callable."""
    import importlib.util
    from importlib.metadata import distribution

    eps = {ep.name: ep for ep in distribution(pkg.replace('_', '-')).entry_points
           if ep.group == 'console_scripts'}
    assert exe in eps, f'{exe} not among {sorted(eps)}'
    module = eps[exe].value.split(':')[0]
    assert importlib.util.find_spec(module) is not None, f'{module} is missing'
    assert callable(eps[exe].load())


@pytest.mark.parametrize('pkg', list(EXECUTABLES))
def test_a_package_installs_exactly_its_own_executables(install_dir, pkg):
    """No executable of another package's module, and no stale one left by an entry point that moved."""
    from importlib.metadata import distribution

    eps = {ep.name: ep.value for ep in distribution(pkg.replace('_', '-')).entry_points
           if ep.group == 'console_scripts'}
    assert sorted(eps) == sorted(EXECUTABLES[pkg])
    assert all(value.split('.')[0] == pkg for value in eps.values()), eps
    installed = sorted(p.name for p in (install_dir / pkg / 'lib' / pkg).iterdir())
    assert installed == sorted(EXECUTABLES[pkg]), f'stale executables: {sorted(set(installed) - set(eps))}'


def test_graph_nodes_and_profiles_are_declared_in_the_ament_index(install_dir):
    """The two declared look-ups of the lower layers (amb_common.harness.known_nodes, profiles.profile_directory)."""
    from ament_index_python.resources import get_resources

    assert sorted(get_resources('amb_graph_nodes')) == ['amb_balancing', 'amb_controller', 'amb_plant']
    assert sorted(get_resources('amb_profiles')) == ['amb_plant']
