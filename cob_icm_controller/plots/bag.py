"""The paper's figures of a recorded run: a bag's topics sampled at the controller's cycles."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..bag.runlog import hold, load_run
from ..bag.schema import BagError


def bag_arrays(path, *, config=None, namespace=None) -> dict:
    """Return a recorded run's arrays at the ``icm_state`` stamps, plus its model and gains.

    Needs ``icm_state``, ``icm_target`` and ``wheel_commands`` (the steer joints' velocities
    are the commanded steering rates); ``joint_states`` adds the measured ICM.  Each topic
    holds its latest value at every cycle.  Raises BagError (one line) otherwise.
    """
    from ..core.base import BaseModel
    from ..core.config import load_all
    from .data import measured_icm
    base, ctrl_cfg, _, _ = load_all(config)
    joints = list(base.steer_joints) + list(base.drive_joints)
    run = load_run(path, joints, namespace=namespace,
                   want=('icm_state', 'icm_target', 'wheel_commands', 'joint_states'))
    ns = run.namespace
    missing = [f'{ns}/{name}' for name in ('icm_state', 'icm_target', 'wheel_commands')
               if getattr(run, name) is None or len(getattr(run, name).stamp_ns) == 0]
    if missing:
        raise BagError(f"bag '{path}' has no messages on {', '.join(missing)}: "
                       'not a recorded controller run')
    n = base.n_wheels
    state, target, commands = run.icm_state, run.icm_target, run.wheel_commands
    order = np.argsort(state.stamp_ns, kind='stable')
    t_ns = state.stamp_ns[order]
    model = BaseModel(base)
    arrays = {'t': (t_ns - t_ns[0]) * 1e-9, 'icm': state.values[order],
              'target': hold(target.stamp_ns, target.values, t_ns),
              'steer_rate_cmd': hold(commands.stamp_ns, commands.velocity[:, :n], t_ns),
              'measured': None, 'model': model, 'gains': ctrl_cfg.gains,
              'label': Path(os.fspath(path)).name}
    joint_run = run.joint_states
    if joint_run is not None and len(joint_run.stamp_ns):
        position = hold(joint_run.stamp_ns, joint_run.position, t_ns)
        velocity = hold(joint_run.stamp_ns, joint_run.velocity, t_ns)
        arrays['measured'] = measured_icm(model, position[:, :n], velocity[:, :n],
                                          velocity[:, n:])
    return arrays


def plot_bag(path: str | os.PathLike[str], out_dir: str | os.PathLike[str], *,
             config: str | os.PathLike[str] | None = None, namespace: str | None = None,
             measured: bool = False) -> list[Path]:
    """Write the paper's figures of a recorded run into ``out_dir``; return the files.

    The bag is read whole before anything is written.  Fig. 8c's force and velocity are
    derived from the recorded ICM (the bag has no controller internals).
    """
    from .figures import plot_run
    a = bag_arrays(path, config=config, namespace=namespace)
    return plot_run(out_dir, a['model'], a['gains'], t=a['t'], target=a['target'],
                    icm=a['icm'], steer_rate_cmd=a['steer_rate_cmd'], actual=a['measured'],
                    title=a['label'], measured=measured)
