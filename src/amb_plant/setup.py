import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'amb_plant'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        # the graph harness' node registry (amb_common.harness.known_nodes)
        ('share/ament_index/resource_index/amb_graph_nodes', ['resource/amb_graph_nodes/' + package_name]),
        # the rig profiles' directory (amb_common.profiles.profile_directory)
        ('share/ament_index/resource_index/amb_profiles', ['resource/amb_profiles/' + package_name]),
        (os.path.join('share', package_name), ['package.xml']),
        (os.path.join('share', package_name, 'profiles'), glob('profiles/*.yaml')),
        (os.path.join('share', package_name, 'profiles', 'truth'), glob('profiles/truth/*.yaml')),
        (os.path.join('share', package_name, 'shafts'), glob('shafts/*.yaml')),
        (os.path.join('share', package_name, 'scenarios'), glob('scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='AMB toolkit maintainers',
    maintainer_email='amb-toolkit@example.org',
    description='Plant simulation node and scenario runner for the active magnetic bearing toolkit.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant_node = amb_plant.plant_node:main',
        ],
    },
)
