"""The suite's split over its workers holds what it says (test/worker_groups.py)."""

import ast
from pathlib import Path
import re

from worker_groups import LOCKSTEP_ONLY, TIMED_COSTS, timed_groups

ROS_TESTS = Path(__file__).resolve().parent / 'ros'
#: what a test that follows the wall clock uses
WALL_CLOCK = re.compile(r"time\.monotonic|time\.time\(|use_sim_time=False"
                        r"|real_time_factor(?!'\s*:\s*0\.0)|fast=False|pytest\.mark\.multiprocess")


def test_the_lockstep_only_modules_exist_and_never_read_the_wall_clock():
    for name in sorted(LOCKSTEP_ONLY):
        path = ROS_TESTS / name
        assert path.is_file(), f'{name} is listed as lockstep-only but is not in test/ros/'
        found = WALL_CLOCK.search(path.read_text())
        assert found is None, f'{name} uses {found.group(0)}: it belongs to a wall_clock group'


def _marked_lockstep(decorators) -> bool:
    return any('mark.lockstep' in ast.unparse(d) for d in decorators)


def test_the_tests_marked_lockstep_never_read_the_wall_clock():
    marked = 0
    for path in sorted(ROS_TESTS.glob('test_*.py')):
        text = path.read_text()
        tree = ast.parse(text)
        whole = any(isinstance(node, ast.Assign) and ast.unparse(node.targets[0]) == 'pytestmark'
                    and 'mark.lockstep' in ast.unparse(node.value) for node in tree.body)
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and node.name.startswith('test_') and (
                    whole or _marked_lockstep(node.decorator_list)):
                marked += 1
                found = WALL_CLOCK.search(ast.get_source_segment(text, node))
                assert found is None, (f'{path.name}::{node.name} uses {found.group(0)}: it '
                                       'belongs to a wall_clock group')
    assert marked >= 10


def test_every_timed_cost_names_a_test_and_the_groups_come_out_balanced():
    here = Path(__file__).resolve().parent
    for key in TIMED_COSTS:
        path, function = key.split('::')
        assert f'def {function}(' in (here / path).read_text(), f'{key} names no test'
    # the costliest first, each to the cheaper group (ties: the first): 9, 8, 4, 3, 3, 1 ->
    # {9, 3, 3} and {8, 4, 1}
    costs = {'a::t': 9, 'b::t': 8, 'c::t': 4, 'd::t': 3}
    groups = timed_groups(['a::t', 'b::t', 'c::t', 'd::t', 'd::t', 'unknown::test'],
                          costs=costs)
    assert groups == [0, 1, 1, 0, 0, 1]
