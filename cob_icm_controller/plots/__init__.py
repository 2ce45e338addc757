"""The paper's figures and the report page, from a simulation's arrays or a recorded bag.

:mod:`.data` computes what the figures draw (no matplotlib); :mod:`.figures` draws Fig. 7a-9b;
:mod:`.bag` reads a recorded run for them; :mod:`.report` writes the HTML page.  matplotlib
is imported only when a figure is drawn.
"""

from .data import figure_names, measured_icm, path_segments  # noqa: F401


def actual_icm(model, steer_angle, steer_rate, drive_rate):
    """Return the measured ICM (K, 3); phi and theta NaN while the base is at rest."""
    return measured_icm(model, steer_angle, steer_rate, drive_rate)


def plot_run(*args, **kwargs):
    """Write the paper's figures of one run (see :func:`.figures.plot_run`)."""
    from .figures import plot_run as plot
    return plot(*args, **kwargs)


def plot_sim(*args, **kwargs):
    """Write the figures of a sim result (see :func:`.figures.plot_sim`)."""
    from .figures import plot_sim as plot
    return plot(*args, **kwargs)


def plot_bag(*args, **kwargs):
    """Write the paper's figures of a recorded run (see :func:`.bag.plot_bag`)."""
    from .bag import plot_bag as plot
    return plot(*args, **kwargs)
