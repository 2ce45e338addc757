"""Schema text, type hashes and type lookup, checked against rosbag2's conventions."""

from __future__ import annotations

import pytest

from bag_testlib import TOPICS
from cob_icm_controller.bag import (
    BagError,
    canonical_type_name,
    message_class,
    message_definition,
    type_hash,
)
from cob_icm_controller.bag.schema import definition_and_encoding, package_share_directory

SEPARATOR = '=' * 80

# rosbag2 Jazzy (LocalMessageDefinitionSource) for geometry_msgs/msg/Twist, written out.
TWIST_EXPECTED = (
    '# This expresses velocity in free space broken into its linear and angular parts.\n'
    '\n'
    'Vector3  linear\n'
    'Vector3  angular\n'
    '\n'
    f'{SEPARATOR}\n'
    'MSG: geometry_msgs/Vector3\n'
    '# This represents a vector in free space.\n'
    '\n'
    '# This is semantically different than a point.\n'
    '# A vector is always anchored at the origin.\n'
    '# When a transform is applied to a vector, only the rotational component is applied.\n'
    '\n'
    'float64 x\n'
    'float64 y\n'
    'float64 z\n'
)


def _msg_file(name: str) -> str:
    """Return the installed .msg text for 'pkg/Type'."""
    package, type_ = name.split('/')
    share = package_share_directory(package)
    assert share is not None, package
    return (share / 'msg' / f'{type_}.msg').read_text(encoding='utf-8')


def test_twist_schema_is_rosbag2s_text() -> None:
    """Twist: own text, a blank line, 80 '=', 'MSG: geometry_msgs/Vector3', its text."""
    assert message_definition('geometry_msgs/msg/Twist') == TWIST_EXPECTED
    assert message_definition('geometry_msgs/Twist') == TWIST_EXPECTED
    assert definition_and_encoding('geometry_msgs/msg/Twist')[1] == 'ros2msg'


def test_odometry_schema_order_is_depth_first_sorted() -> None:
    """Odometry: dependencies depth first, each level sorted by name, each type once."""
    order = [  # worked out by hand from the .msg files
        'geometry_msgs/PoseWithCovariance',
        'geometry_msgs/Pose',
        'geometry_msgs/Point',
        'geometry_msgs/Quaternion',
        'geometry_msgs/TwistWithCovariance',
        'geometry_msgs/Twist',
        'geometry_msgs/Vector3',
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ]
    expected = _msg_file('nav_msgs/Odometry') + ''.join(
        f'\n{SEPARATOR}\nMSG: {name}\n{_msg_file(name)}' for name in order)
    text = message_definition('nav_msgs/msg/Odometry')
    assert text == expected
    assert text.count('MSG: ') == len(order)
    # comments are kept verbatim, trailing blanks too (builtin_interfaces/Time has one)
    assert '# Includes the frame id of the pose parent.\n' in text
    assert 'to be added to the seconds component. \n' in text


def test_each_dependency_once() -> None:
    """A type reached twice (TwistStamped's Vector3 twice, Time via Header) appears once."""
    for type_name in TOPICS.values():
        text = message_definition(type_name)
        headers = [line for line in text.split('\n') if line.startswith('MSG: ')]
        assert len(headers) == len(set(headers)), type_name
        assert all(not h.startswith('MSG: ') or h.count('/') == 1 for h in headers)


@pytest.mark.parametrize('type_name', sorted(set(TOPICS.values())))
def test_schema_parses_with_rosbags(type_name: str) -> None:
    """The independent rosbags parser reads every type out of our schema text."""
    from rosbags.typesys import get_types_from_msg
    types = get_types_from_msg(message_definition(type_name), type_name)
    assert type_name in types
    cls = message_class(type_name)
    rosbags_fields = [f[0] for f in types[type_name][1]]
    assert rosbags_fields == list(cls.get_fields_and_field_types())


@pytest.mark.parametrize('type_name', sorted(set(TOPICS.values())))
def test_type_hash_matches_rosbags(type_name: str) -> None:
    """RIHS01 hash from the installed .json equals rosbags' own computation."""
    from rosbags.typesys import Stores, get_typestore
    expected = get_typestore(Stores.ROS2_JAZZY).hash_rihs01(type_name)
    assert type_hash(type_name) == expected
    assert type_hash(type_name).startswith('RIHS01_')


def test_message_class_and_names() -> None:
    """Both name forms resolve; unknown names give a one-line BagError."""
    from geometry_msgs.msg import Twist
    assert message_class('geometry_msgs/msg/Twist') is Twist
    assert message_class('geometry_msgs/Twist') is Twist
    assert canonical_type_name('nav_msgs/Odometry') == 'nav_msgs/msg/Odometry'
    for bad in ('geometry_msgs/msg/NoSuchType', 'no_such_pkg/msg/Thing', 'Twist', 'a/b/c/d',
                '', 'geometry_msgs/srv/Twist'):
        with pytest.raises(BagError) as err:
            message_class(bad)
        assert '\n' not in str(err.value)
        assert isinstance(err.value, ValueError)


def test_unknown_type_definition() -> None:
    """A type with no installed definition raises BagError, as does a malformed name."""
    with pytest.raises(BagError, match='no definition'):
        message_definition('no_such_pkg/msg/Thing')
    with pytest.raises(BagError):
        message_definition('not a type')
    assert type_hash('no_such_pkg/msg/Thing') == ''


def test_lookup_without_ament_prefix_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Definitions are found with AMENT_PREFIX_PATH unset and with it naming another tree."""
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert package_share_directory('geometry_msgs') is not None
    monkeypatch.setenv('AMENT_PREFIX_PATH', '/nonexistent/install')
    assert package_share_directory('geometry_msgs') is not None
    definition_and_encoding.cache_clear()
    assert message_definition('geometry_msgs/msg/Twist') == TWIST_EXPECTED
