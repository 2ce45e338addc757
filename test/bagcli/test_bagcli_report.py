"""``cob-icm report`` of a recorded bag: the page embeds the bag's figures and metrics."""

from __future__ import annotations

from pathlib import Path
import sys

import numpy as np

from bagcli_testlib import write_sim_run
from cob_icm_controller.cli import main
from cob_icm_controller.plots import data

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'plots'))
from report_testlib import Page, is_png  # noqa: E402


def test_report_of_a_bag(tmp_path, capsys):
    """A 4 s recorded fig8 run: Fig. 7 and Fig. 8 embedded, the rates of its wheel_commands."""
    bag = tmp_path / 'run'
    result = write_sim_run(bag, duration=4.0)
    assert main(['report', str(bag), '-o', str(tmp_path / 'rep')]) == 0
    page = Page((tmp_path / 'rep' / 'report.html').read_text(encoding='utf-8'))
    assert len(page.images) == len(data.FIG7 + data.FIG8)
    assert all(is_png(img) for img in page.images)
    rates = np.abs(result.log.steer_rate_cmd)
    assert page.table['max_steer_rate'] == [f'{rates.max():.4g}']
    assert page.table['p99_steer_rate_worst_wheel'] == [
        f'{np.percentile(rates.max(axis=1), 99):.4g}']
    assert page.table['cycles'] == ['80']
    assert 'min_icm_axis_distance_measured' in page.table
