"""The suite's split over its workers holds what it says (test/worker_groups.py)."""

from pathlib import Path
import re

from worker_groups import LOCKSTEP_ONLY

ROS_TESTS = Path(__file__).resolve().parent / 'ros'
#: what a test that follows the wall clock uses
WALL_CLOCK = re.compile(r'time\.monotonic|time\.time\(|use_sim_time=False|real_time_factor'
                        r'|fast=False|pytest\.mark\.multiprocess')


def test_the_lockstep_only_modules_exist_and_never_read_the_wall_clock():
    for name in sorted(LOCKSTEP_ONLY):
        path = ROS_TESTS / name
        assert path.is_file(), f'{name} is listed as lockstep-only but is not in test/ros/'
        found = WALL_CLOCK.search(path.read_text())
        assert found is None, f'{name} uses {found.group(0)}: it belongs to the wall_clock group'
