"""A top view of the base as a recorded run shows it: the icm_markers and the wheels.

``python -m cob_icm_controller.scene_figure BAG -o scene.png [--at S]`` draws, for the
``icm_markers`` array nearest ``--at`` seconds into the bag (default: the middle), what a 3D
viewer shows from above in ``base_link``: the chassis and the four caster modules with their
wheels turned to the measured steering angles (``joint_states`` of the same time; geometry
from ``robot_description`` when the bag has it, else config/cob3.yaml), the keep-out regions
and singular points, the ICM, the wheels' contact-point velocities and the commanded twist.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import numpy as np

from .core.base import BaseConfig
from .core.description import CASTER_RADIUS, WHEEL_WIDTH


def base_from_urdf(text: str, fallback: BaseConfig) -> BaseConfig:
    """Return the axes, wheel radius and offset the URDF says (names as in ``fallback``)."""
    robot = ET.fromstring(text)
    joints = {j.get('name'): j for j in robot.iter('joint')}
    axes, offset = [], fallback.wheel_offset
    for steer, drive in zip(fallback.steer_joints, fallback.drive_joints):
        if steer not in joints or drive not in joints:
            return fallback
        x, y, _ = (float(v) for v in joints[steer].find('origin').get('xyz').split())
        axes.append((x, y))
        offset = float(joints[drive].find('origin').get('xyz').split()[1])
    return BaseConfig(axes=tuple(axes), wheel_offset=offset,
                      wheel_radius=fallback.wheel_radius,
                      steer_joints=fallback.steer_joints, drive_joints=fallback.drive_joints)


def draw(ax, base: BaseConfig, steer_angle, markers) -> None:
    """Draw the base (at the steering angles) and the markers (visualization_msgs) on ``ax``."""
    from matplotlib.patches import Circle, Polygon, Rectangle
    xs = [x for x, _ in base.axes]
    ys = [y for _, y in base.axes]
    ax.add_patch(Rectangle((min(xs) - CASTER_RADIUS, min(ys) - CASTER_RADIUS),
                           max(xs) - min(xs) + 2 * CASTER_RADIUS,
                           max(ys) - min(ys) + 2 * CASTER_RADIUS,
                           facecolor='#8c99a6', alpha=0.35, edgecolor='#56606a', zorder=1))
    for (x, y), psi in zip(base.axes, steer_angle):
        ax.add_patch(Circle((x, y), CASTER_RADIUS, facecolor='#404040', alpha=0.5, zorder=2))
        c, s = math.cos(psi), math.sin(psi)
        cx, cy = x - base.wheel_offset * s, y + base.wheel_offset * c     # wheel centre
        r, w = base.wheel_radius, WHEEL_WIDTH / 2
        corners = [(cx + c * dx - s * dy, cy + s * dx + c * dy)
                   for dx, dy in ((-r, -w), (r, -w), (r, w), (-r, w))]
        ax.add_patch(Polygon(corners, closed=True, facecolor='#111111', zorder=3))
    labelled = set()
    for m in markers:
        if getattr(m, 'action', 0) != 0:
            continue
        color = (m.color.r, m.color.g, m.color.b)
        label = {'keep_out': 'keep-out regions (eq 17 ellipses)',
                 'singular_points': 'singular points (steering axes)', 'icm': 'ICM',
                 'contact_velocity': 'contact-point velocities',
                 'command': 'commanded twist'}.get(m.ns)
        label = None if label in labelled else label
        labelled.add(label)
        if m.type == 4:                                      # LINE_STRIP
            pts = np.array([(p.x, p.y) for p in m.points])
            ax.plot(pts[:, 0], pts[:, 1], color=color, lw=1.2, label=label, zorder=4)
        elif m.type == 2:                                    # SPHERE
            p = m.pose.position
            ax.add_patch(Circle((p.x, p.y), m.scale.x / 2, color=color, zorder=6,
                                label=label))
        elif m.type == 0 and len(m.points) == 2:             # ARROW
            a, b = m.points
            ax.annotate('', xy=(b.x, b.y), xytext=(a.x, a.y), zorder=7,
                        arrowprops=dict(arrowstyle='-|>', color=color, lw=2))
            ax.plot([], [], color=color, lw=2, label=label)
        elif m.type == 9:                                    # TEXT_VIEW_FACING
            ax.set_title(m.text, fontsize=9)


def render(bag_path: str | Path, out: str | Path, at: float | None = None) -> Path:
    """Render the bag's scene at ``at`` s (default: the middle of the bag) to ``out``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from .bag.reader import BagReader
    from .bag.schema import BagError
    from .core.config import base_config, load_params, resolve_config
    reader = BagReader(bag_path)
    start, end = reader.start_ns, reader.end_ns
    when = (start + end) // 2 if at is None else start + int(round(at * 1e9))
    base = base_config(load_params(resolve_config(None), 'icm_controller'))
    last = fixed = joints = None      # latest array, latest one with the fixed markers
    for topic, _type, log_ns, _pub, msg in reader.decoded(
            ['/robot_description', '/icm_markers', '/joint_states']):
        if topic == '/robot_description':
            base = base_from_urdf(msg.data, base)
            continue
        if log_ns > when and last is not None:
            break
        if topic == '/icm_markers':
            last = (log_ns, list(msg.markers))
            if any(m.ns == 'keep_out' for m in msg.markers):
                fixed = list(msg.markers)
        elif topic == '/joint_states':
            joints = msg
    if last is None:
        raise BagError(f'{bag_path}: no icm_markers recorded')
    steer = np.zeros(base.n_wheels)
    if joints is not None:
        index = {name: i for i, name in enumerate(joints.name)}
        steer = np.array([joints.position[index[j]] for j in base.steer_joints])
    drawn = last[1]
    if fixed is not None and fixed is not last[1]:
        drawn = drawn + [m for m in fixed if m.ns in ('keep_out', 'singular_points')]
    fig, ax = plt.subplots(figsize=(7, 6.2))
    draw(ax, base, steer, drawn)
    ax.set_aspect('equal')
    ax.set_xlim(-0.8, 0.8)
    ax.set_ylim(-0.7, 0.9)
    ax.set_xlabel('x (m, base_link)')
    ax.set_ylabel('y (m, base_link)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='lower right', fontsize=8)
    fig.text(0.01, 0.01, f'{Path(bag_path).name}, t = {(last[0] - start) * 1e-9:.2f} s',
             fontsize=7, color='#666666')
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return out


def main(argv=None) -> int:
    """Command line: BAG -o PNG [--at S]."""
    parser = argparse.ArgumentParser(prog='python -m cob_icm_controller.scene_figure',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('bag')
    parser.add_argument('-o', '--out', required=True)
    parser.add_argument('--at', type=float, default=None, help='s into the bag')
    args = parser.parse_args(argv)
    from .bag.schema import BagError
    try:
        print(render(args.bag, args.out, args.at))
    except BagError as exc:
        print(f'scene_figure: error: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
