"""The launch file and the Foxglove layout name only what the package has.

``launch`` is not on PyPI: the launch file is read as Python source (ast), not run.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path
import re

import pytest

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / 'launch' / 'cob3.launch.py'
LAYOUT = REPO / 'foxglove' / 'cob3_layout.json'
SETUP = (REPO / 'setup.py').read_text()


def console_scripts() -> dict:
    """Return {executable: module path} of setup.py's entry points."""
    found = re.findall(r"f'([\w-]+) = \{PACKAGE\}\.([\w.]+):main'", SETUP)
    return {exe: REPO / 'cob_icm_controller' / (mod.replace('.', '/') + '.py')
            for exe, mod in found}


def launch_nodes() -> list[dict]:
    """Return the keyword arguments (as source values) of every Node(...) in the launch file."""
    tree = ast.parse(LAUNCH.read_text())
    nodes = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'Node':
            nodes.append({kw.arg: kw.value for kw in call.keywords})
    return nodes


def test_every_executable_the_launch_file_starts_is_an_entry_point() -> None:
    nodes = launch_nodes()
    exes = {ast.literal_eval(n['executable']) for n in nodes}
    assert {'fake_base', 'icm_controller', 'teleop_joy', 'cob-icm'} <= exes
    assert exes <= set(console_scripts())
    assert all(ast.literal_eval(n['package']) == 'cob_icm_controller'
               if isinstance(n['package'], ast.Constant) else n['package'].id == 'PACKAGE'
               for n in nodes)


def test_the_parameter_file_it_names_is_installed() -> None:
    text = LAUNCH.read_text()
    match = re.search(r"PathJoinSubstitution\(\[FindPackageShare\(PACKAGE\), "
                      r"'(\w+)', '([\w.]+)'\]\)", text)
    assert match, 'no parameter file found in the launch file'
    folder, name = match.groups()
    assert (REPO / folder / name).is_file()
    assert f"share/{{PACKAGE}}/{folder}" in SETUP             # installed by data_files
    assert "share/{PACKAGE}/launch', sorted(glob('launch/*.launch.py'))" in SETUP


def test_every_remap_renames_a_topic_the_node_uses() -> None:
    scripts = console_scripts()
    remaps = 0
    for node in launch_nodes():
        if 'remappings' not in node:
            continue
        source = scripts[ast.literal_eval(node['executable'])].read_text()
        for old, _new in ast.literal_eval(node['remappings']):
            remaps += 1
            assert f"'{old}'" in source, f'{old} is not a topic of that node'
    assert remaps >= 1


def test_the_recorder_records_topics_the_nodes_publish() -> None:
    tree = ast.parse(LAUNCH.read_text())
    recorded = next(ast.literal_eval(n.value) for n in ast.walk(tree)
                    if isinstance(n, ast.Assign) and getattr(n.targets[0], 'id', '') == 'RECORDED')
    package = REPO / 'cob_icm_controller'
    # the nodes' own topic names, and the input sources' defaults in the parameter table
    sources = ''.join(p.read_text() for p in [*(package / 'ros').glob('*.py'),
                                              package / 'core' / 'parameters.py'])
    for topic in recorded:
        assert f"'{topic}'" in sources, topic


def layout_panels(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return layout_panels(node['first']) + layout_panels(node['second'])


def test_layout_panels_and_topics_exist(context) -> None:
    from cob_icm_controller.ros.live_view import LiveViewNode
    layout = json.loads(LAYOUT.read_text())
    panels = layout_panels(layout['layout'])
    assert sorted(panels) == sorted(layout['configById'])
    assert any(p.startswith('3D!') for p in panels)
    view = LiveViewNode(context=context, server=False)
    try:
        live = {'/tf', '/scene', '/odom', *view.json}
    finally:
        view.destroy_node()
    # what a recorded run carries (the demo's bag)
    bag = {'/icm_state', '/icm_target', '/joint_states', '/wheel_slip', '/icm_markers',
           '/robot_description', '/odom', '/tf'}
    topics = set()
    for config in layout['configById'].values():
        topics |= set(config.get('topics', {}))
        for path in config.get('paths', []) + [config.get('xAxisPath') or {'value': ''}]:
            if path['value']:
                topics.add(path['value'].split('.')[0])
    assert topics and topics <= live | bag, topics - live - bag
    assert '/scene' in topics and '/icm_markers' in topics       # live and bag alike


@pytest.mark.parametrize('folder', ['urdf', 'launch', 'foxglove'])
def test_package_data_folders_are_installed(folder) -> None:
    assert f"(f'share/{{PACKAGE}}/{folder}'" in SETUP
    assert any((REPO / folder).iterdir())
