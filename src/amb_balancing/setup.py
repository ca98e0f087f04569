import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'amb_balancing'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        # the graph harness' node registry (amb_common.harness.known_nodes)
        ('share/ament_index/resource_index/amb_graph_nodes', ['resource/amb_graph_nodes/' + package_name]),
        (os.path.join('share', package_name), ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='AMB toolkit maintainers',
    maintainer_email='amb-toolkit@example.org',
    description='Recording, analysis and influence-coefficient balancing for the active magnetic bearing toolkit.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'recorder_node = amb_balancing.recorder_node:main',
            'analyze = amb_balancing.analyze:main',
            'balancing_node = amb_balancing.balancing_node:main',
            'balance_scenario = amb_balancing.balance_scenario:main',
            'sensitivity_sweep = amb_balancing.sensitivity_sweep:main',
            'stiffness_identification = amb_balancing.stiffness_identification:main',
            'compare_suppression = amb_balancing.compare_suppression_cli:main',
            'speed_ramp = amb_balancing.speed_ramp_cli:main',
            'calibrate_rig = amb_balancing.calibrate_rig:main',
            'campaign = amb_balancing.campaign_cli:main',
            'run_scenario = amb_balancing.run_scenario_cli:main',
        ],
    },
)
