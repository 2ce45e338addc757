"""Which tests share the serial xdist worker (test/conftest.py puts them there)."""

#: the ROS test modules that run on simulated time only (lockstep rigs, no wall-clock pace
#: asserted or needed): the others of test/ros/ belong to the wall_clock group, but for their
#: tests marked ``lockstep``
LOCKSTEP_ONLY = {'test_convert_points.py', 'test_ros_colcon.py', 'test_ros_demo_scene.py',
                 'test_ros_demo_shortfalls.py', 'test_ros_jazzy_outputs.py',
                 'test_ros_launch_layout.py', 'test_ros_params.py', 'test_ros_points.py',
                 'test_ros_runtime_args.py', 'test_ros_runtime_change.py',
                 'test_ros_safety_inprocess.py', 'test_ros_soak.py'}

#: how many serial groups the timed tests (processes, wall-clock pace) are split into: each
#: runs on a worker of its own (pytest.ini starts one more for the tests that only compute)
WALL_CLOCK_GROUPS = 2
