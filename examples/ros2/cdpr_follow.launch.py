"""ROS 2 launch file (for a full ROS 2 installation with `launch` and `launch_ros`).

    ros2 launch examples/ros2/cdpr_follow.launch.py sim:=true

Starts the controller node (configured and activated by the launch file through its
lifecycle events) and, with sim:=true, the simulated robot. On a real robot leave sim at
false: the controller then talks to your sensors, camera pipeline and the ros2_control
JointGroupVelocityController named in robot.yaml.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, TimerAction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration

HERE = Path(__file__).resolve().parent


def generate_launch_description() -> LaunchDescription:
    params = str(HERE / "robot.yaml")
    sim = ExecuteProcess(cmd=["cdpr-follow", "ros2", "sim", "--ros-args", "--params-file",
                              params], output="screen",
                         condition=IfCondition(LaunchConfiguration("sim")))
    controller = ExecuteProcess(cmd=["cdpr-follow", "ros2", "controller", "--ros-args",
                                     "--params-file", params], output="screen")
    # configure, then activate: nothing moves before
    bring_up = TimerAction(period=3.0, actions=[ExecuteProcess(
        cmd=["cdpr-follow", "ros2", "lifecycle", "/cdpr_follow_controller", "configure",
             "activate"], output="screen")])
    return LaunchDescription([
        DeclareLaunchArgument("sim", default_value="false",
                              description="also start the simulated robot"),
        sim, controller, bring_up,
    ])
