import os

from setuptools import find_packages, setup

package_name = 'amb_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        # the graph harness' node registry (amb_common.harness.known_nodes)
        ('share/ament_index/resource_index/amb_graph_nodes', ['resource/amb_graph_nodes/' + package_name]),
        (os.path.join('share', package_name), ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='AMB toolkit maintainers',
    maintainer_email='amb-toolkit@example.org',
    description='Controllers, speed estimation and design tools for the active magnetic bearing toolkit.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'controller_node = amb_controller.controller_node:main',
            'speed_estimator_node = amb_controller.speed_estimator_node:main',
            'root_locus_design = amb_controller.root_locus:main',
        ],
    },
)
