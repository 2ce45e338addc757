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

#: the timed tests' wall times (s, each parameter set, rounded; measured on a 2-core machine
#: with the whole suite running) by ``path::function`` below test/, for balancing the
#: groups; a test not listed counts 1 s. Only the balance depends on them, never a result.
TIMED_COSTS = {
    # the docs' one timed block (two processes recording the fig8 scenario at its pace)
    'test_docs.py::test_runnable_block': 17.5,
    'ros/test_ros_flood_processes.py::test_controller_process_keeps_its_rate_under_a_'
    'kilohertz_flood_from_two_processes': 13,
    'bagcli/test_bagcli_check_runs.py::test_cross_process_run_checks_clean': 11.5,
    'ros/test_ros_safety_processes.py::test_a_controller_stalled_on_fast_simulated_time_'
    'sees_one_source_of_joint_states': 8,
    'ros/test_ros_demo_isolation.py::test_a_foreign_clock_neither_reaches_the_demo_nor_'
    'stalls_it': 8,
    'ros/test_ros_safety_processes.py::test_a_foreign_clock_and_a_missing_clock_are_said_'
    'within_two_seconds': 7.5,
    'ros/test_ros_safety_processes.py::test_huge_joint_states_neither_starve_the_loop_nor_'
    'get_read': 7.5,
    'ros/test_ros_demo_isolation.py::test_demo_is_not_reached_by_other_ros_traffic_unless_'
    'asked': 5.5,
    'ros/test_ros_attack.py::test_a_second_forward_controller_is_refused_by_the_base': 4.5,
    'ros/test_ros_safety_processes.py::test_a_second_controller_is_an_error_within_seconds': 4.5,
    'bagcli/test_bagcli_check_runs.py::test_cycle_inputs_without_the_guard_entries_compare_'
    'the_core': 4.5,
    'ros/test_ros_safety_processes.py::test_a_frozen_controller_resumes_from_the_braked_'
    'wheels_not_its_belief': 4.5,
    'ros/test_ros_live_view.py::test_demo_serves_its_run_to_a_websocket_client': 4,
    'bagcli/test_bagcli_check_runs.py::test_realtime_demo_checks_clean': 4,
    'bagcli/test_bagcli_record.py::test_record_process_finishes_bag_on_sigint': 4,
    'bagcli/test_bagcli_record.py::test_record_on_a_terminal_that_closes_finishes_the_bag_'
    'and_exits_0': 4,
    'ros/test_ros_safety_processes.py::test_a_restarted_base_is_driven_from_its_own_state': 4,
    'ros/test_ros_safety_processes.py::test_a_second_source_of_joint_states_brings_the_'
    'base_to_rest_smoothly_and_is_an_error': 3.5,
    'ros/test_ros_bad_input.py::test_a_flood_on_every_input_keeps_the_control_rate_and_'
    'memory_bounded': 3.5,
    'ros/test_ros_multiprocess.py::test_controller_and_fake_base_processes_follow_twist_'
    'from_a_third': 3,
    'ros/test_ros_safety_processes.py::test_signals_during_the_ramp_still_end_in_rest': 2.5,
    'ros/test_ros_attack.py::test_a_trajectory_controller_beside_a_forward_one_is_an_error_'
    'for_both': 2.5,
    'ros/test_ros_safety_processes.py::test_use_sim_time_set_at_run_time_without_a_clock_'
    'is_said': 2.5,
    'ros/test_ros_bad_input.py::test_a_steady_stream_of_twists_beyond_the_limits_is_logged_'
    'once_then_counted': 2.5,
    'ros/test_ros_controller.py::test_close_ramps_the_base_to_rest_within_limits': 2.5,
    'bagcli/test_bagcli_replay.py::test_replay_command_in_its_own_process': 2,
    'bagcli/test_bagcli_drive.py::test_replayed_teleop_bag_drives_the_base': 2,
    'ros/test_ros_fake_base.py::test_publishes_clock_paced_by_the_real_time_factor': 2,
    'ros/test_ros_executor.py::test_console_scripts_on_the_executor_drive_and_stop_on_sigterm': 2,
    'ros/test_ros_executor.py::test_run_main_keeps_a_timer_running_under_a_message_flood': 2,
    'ros/test_ros_demo.py::test_a_demo_whose_teardown_hangs_ends_with_the_bag_finished': 2.5,
}


def timed_groups(keys, groups: int = WALL_CLOCK_GROUPS, costs: dict = TIMED_COSTS) -> list:
    """Return a group index per key (``path::function``): the costliest first, each to the
    group with the least cost so far (ties: the lower index), so that the groups end close.
    """
    cost = [costs.get(key, 1.0) for key in keys]
    totals = [0.0] * groups
    found = [0] * len(cost)
    for i in sorted(range(len(cost)), key=lambda i: (-cost[i], i)):
        k = min(range(groups), key=lambda g: (totals[g], g))
        found[i] = k
        totals[k] += cost[i]
    return found
