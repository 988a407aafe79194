"""Launch the payload_id simulator and identifier (ROS 2 Humble or newer).

    ros2 launch payload_id payload_id.launch.py
    ros2 launch payload_id payload_id.launch.py params_file:=paper_full_states.yaml \
        namespace:=arm1 use_sim_time:=false real_time_factor:=1.0 record:=true bag_dir:=run1

``params_file`` is a file name in the package's ``share/payload_id/msg_configs`` or an absolute
path (``PathJoinSubstitution`` joins with ``os.path.join``, so an absolute path wins).
``record:=true`` also runs ``ros2 bag record -s mcap`` on the suite topics (in the namespace);
an empty ``bag_dir`` records to ``payload_id_YYYY_MM_DD-HH_MM_SS`` in the current directory.
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from payload_id.config import DEFAULT_MSG_CONFIG
from payload_id.nodes.samples import SUITE_TOPICS

PACKAGE = 'payload_id'
#: the spellings of a boolean launch argument accepted here (launch's conditions lower-case
#: theirs and take true/false/1/0, launch/conditions/evaluate_condition_expression_impl.py)
BOOLEANS = ['true', 'false', 'True', 'False', '1', '0']


def _true(flag):
    """'True' when the boolean launch argument ``flag`` is set, else 'False'."""
    return PythonExpression(["'", flag, "'.lower() in ('true', '1')"])


def _check_params_file(context, params_path, shipped_dir):
    """Stop the launch when the params file does not exist: launch_ros would only warn and
    start both nodes on their built-in defaults (launch_ros/actions/node.py)."""
    path = params_path.perform(context)
    if not os.path.isfile(path):
        shipped = shipped_dir.perform(context)
        names = sorted(os.listdir(shipped)) if os.path.isdir(shipped) else []
        raise RuntimeError(f"params_file {path!r} does not exist (the shipped files in "
                           f"{shipped}: {', '.join(names) or 'none found'}; or give an "
                           "absolute path)")
    return []


def _check_recorder(context, record):
    """With record:=true, stop the launch when the MCAP storage plugin is missing: ros2 bag
    record builds its -s choices from the registered writers (ros2bag/verb/record.py), so
    '-s mcap' would exit at once on an argparse error, and the simulator would wait its
    wait_timeout for the second subscriber before starting without a recording."""
    if record.perform(context).lower() not in ('true', '1'):
        return []
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        get_package_share_directory('rosbag2_storage_mcap')
    except PackageNotFoundError:
        raise RuntimeError(
            "record:=true records with 'ros2 bag record -s mcap', which needs the MCAP storage "
            "plugin, and rosbag2_storage_mcap is not installed: sudo apt install "
            "ros-$ROS_DISTRO-rosbag2-storage-mcap (or rosdep install --from-paths src "
            "--ignore-src: package.xml lists it), or record without record:=true") from None
    return []


def _namespace_prefix(namespace):
    """'' for the root namespace, else '/ns' (leading/trailing slashes normalised)."""
    return PythonExpression([
        "'/' + '", namespace, "'.strip('/') if '", namespace, "'.strip('/') else ''"])


def _record_topics(namespace):
    """Absolute names of every suite topic: ros2 bag record resolves names in '/'."""
    prefix = _namespace_prefix(namespace)
    return [topic if topic.startswith('/') else [prefix, '/' + topic] for topic in SUITE_TOPICS]


def generate_launch_description():
    """Simulator + identifier sharing one params file; optional MCAP recording."""
    params_file = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    use_sim_time = LaunchConfiguration('use_sim_time')
    record = LaunchConfiguration('record')
    bag_dir = LaunchConfiguration('bag_dir')
    real_time_factor = LaunchConfiguration('real_time_factor')

    shipped_dir = PathJoinSubstitution([FindPackageShare(PACKAGE), 'msg_configs'])
    params_path = PathJoinSubstitution([FindPackageShare(PACKAGE), 'msg_configs', params_file])
    bag_output = PythonExpression([
        "'", bag_dir, "' or 'payload_id_' + __import__('time').strftime('%Y_%m_%d-%H_%M_%S')"])

    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=DEFAULT_MSG_CONFIG,
            description='params file in share/payload_id/msg_configs, or an absolute path'),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='ROS namespace of both nodes and their topics'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false', choices=BOOLEANS,
            description='passed to both nodes for tools that expect it (their stamps are '
                        'simulation time; nothing here publishes /clock)'),
        DeclareLaunchArgument(
            'real_time_factor', default_value='1.0',
            description='simulator speed: 1.0 real time, 0 as fast as readers acknowledge '
                        '(overrides the params file)'),
        DeclareLaunchArgument(
            'record', default_value='false', choices=BOOLEANS,
            description='also record the suite topics with ros2 bag record -s mcap'),
        DeclareLaunchArgument(
            'bag_dir', default_value='',
            description='output directory of the recording (must not exist); '
                        'empty: payload_id_<date-time>'),
        OpaqueFunction(function=_check_params_file, args=[params_path, shipped_dir]),
        OpaqueFunction(function=_check_recorder, args=[record]),
        Node(
            package=PACKAGE, executable='simulator', name='simulator',
            namespace=namespace, output='screen',
            parameters=[params_path, {
                'use_sim_time': ParameterValue(_true(use_sim_time), value_type=bool),
                'real_time_factor': ParameterValue(real_time_factor, value_type=float),
                # the identifier started beside it (and the recorder with record:=true) must
                # see the first sample: wait for them
                'wait_for_subscribers': ParameterValue(
                    PythonExpression(["2 if ", _true(record), " else 1"]), value_type=int),
            }]),
        Node(
            package=PACKAGE, executable='identifier', name='identifier',
            namespace=namespace, output='screen',
            parameters=[params_path, {
                'use_sim_time': ParameterValue(_true(use_sim_time), value_type=bool),
            }]),
        ExecuteProcess(
            cmd=['ros2', 'bag', 'record', '-s', 'mcap', '-o', bag_output,
                 *_record_topics(namespace)],
            output='screen',
            condition=IfCondition(_true(record))),
    ])
