"""
The flexjoint graph for a full ROS 2 install: ``ros2 launch flexjoint_ros flexjoint.launch.py``.

The same nodes and parameter files as ``flexjoint run`` (tools/runner.py; a test
checks the two agree): robot.yaml, the scenario, then the node's own file.
Arguments: ``namespace`` (moves every topic of the graph, ``clock`` included; the
config files' ``/**/<node>`` sections reach the nodes in any namespace), ``scenario``
(a scenario YAML), ``bag_path`` (the recorder's new bag; required by the
recorder). ``flexjoint run`` adds what a launch file cannot know in advance
(run_info, the recorder's topic list, a free domain): use it for recorded runs.
Set the middleware first, as for nodes started by hand (README): e.g.
``FASTRTPS_DEFAULT_PROFILES_FILE=$P/fastdds_loopback.xml``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

# the runner's order (flexjoint_ros.param_files.NODE_NAMES); the recorded topics are
# relative, as the runner's (tools/runner.recorded_topics): the recorder resolves them
NODES = ('plant_simulator', 'encoder_quantizer', 'axis_controller', 'process_force',
         'observer', 'bag_recorder')
RECORDED = ('clock:rosgraph_msgs/msg/Clock',
            'plant/joint_states:sensor_msgs/msg/JointState',
            'plant/motor_states:sensor_msgs/msg/JointState',
            'motor_encoder/joint_states:sensor_msgs/msg/JointState',
            'axis_controller/motor_torque:sensor_msgs/msg/JointState',
            'process_force/wrench:geometry_msgs/msg/WrenchStamped',
            'observer/joint_states:sensor_msgs/msg/JointState',
            'estimated_wrench:geometry_msgs/msg/WrenchStamped',
            'flexjoint/run_info:std_msgs/msg/String',
            'flexjoint/run_state:std_msgs/msg/String',
            'flexjoint/parameter_changes:std_msgs/msg/String')


def parameter_files(config: str, node: str, scenario) -> list:
    """Return robot.yaml, the scenario, then the node's own file if it has one."""
    files = [os.path.join(config, 'robot.yaml'), scenario]
    own = os.path.join(config, f'{node}.yaml')
    if os.path.exists(own):
        files.append(own)
    return files


def generate_launch_description():
    config = os.path.join(get_package_share_directory('flexjoint_ros'), 'config')
    namespace = LaunchConfiguration('namespace')
    scenario = LaunchConfiguration('scenario')
    actions = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every topic of the graph'),
        DeclareLaunchArgument('scenario',
                              default_value=os.path.join(config, 'scenario_paper.yaml'),
                              description='scenario parameter file'),
        DeclareLaunchArgument('bag_path', default_value='flexjoint_bag',
                              description='bag directory the recorder creates'),
    ]
    for node in NODES:
        params = parameter_files(config, node, scenario)
        if node == 'bag_recorder':
            params.append({'bag_path': LaunchConfiguration('bag_path'),
                           'topics': list(RECORDED)})
        actions.append(Node(package='flexjoint_ros', executable=node, name=node,
                            namespace=namespace, parameters=params, output='screen'))
    return LaunchDescription(actions)
