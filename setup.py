from glob import glob

from setuptools import find_packages, setup

package_name = 'flexjoint_ros'

# One executable per node, for `ros2 run flexjoint_ros <name>`: each name is a module
# flexjoint_ros/nodes/<name>.py with a main().
NODE_EXECUTABLES = [
    'plant_simulator',
    'encoder_quantizer',
    'axis_controller',
    'process_force',
    'observer',
    'bag_recorder',
    'visualizer',
]
# the read-only gateway of `flexjoint run --discovery subnet` (nodes/gateway.py)
GATEWAY_EXECUTABLE = 'flexjoint_gateway = flexjoint_ros.nodes.gateway:main'

CONSOLE_SCRIPTS = [
    'flexjoint = flexjoint_ros.tools.cli:console_main',
    GATEWAY_EXECUTABLE,
] + [
    f'{name} = {package_name}.nodes.{name}:main' for name in NODE_EXECUTABLES
]


def main():
    setup(
        name=package_name,
        version='0.1.0',
        packages=find_packages(exclude=['test', 'test.*']),
        data_files=[
            ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
            ('share/' + package_name, ['package.xml']),
            # the parameter files and the Fast DDS profile of a graph run; the Foxglove
            # layout and the RViz configuration of the visualizer's markers
            ('share/' + package_name + '/config',
             sorted(glob('config/*.yaml') + glob('config/*.xml') + glob('config/*.json')
                    + glob('config/*.rviz'))),
            # for full ROS installs: the launch file and the robot description
            ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
            ('share/' + package_name + '/urdf', sorted(glob('urdf/*.urdf'))),
        ],
        install_requires=['setuptools'],
        zip_safe=True,
        maintainer='flexjoint_ros developers',
        maintainer_email='dev@example.com',
        keywords=['ROS'],
        classifiers=[
            'Intended Audience :: Developers',
            'License :: OSI Approved :: Apache Software License',
            'Programming Language :: Python',
            'Topic :: Scientific/Engineering',
        ],
        description=(
            'Simulation, cascade control and high-gain observation of a flexible-joint '
            'SCARA robot during machining, as a ROS 2 node graph.'
        ),
        license='Apache-2.0',
        tests_require=['pytest'],
        entry_points={
            'console_scripts': CONSOLE_SCRIPTS,
        },
    )


# setuptools, pip and colcon all execute this file as __main__; the guard lets
# test/test_package_layout.py import CONSOLE_SCRIPTS without running setup().
if __name__ == '__main__':
    main()
