"""``cob-icm report``: one self-contained HTML page of a scenario run or a sim --plot directory."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from report_testlib import Page, is_png

from cob_icm_controller.cli import main
from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate
from cob_icm_controller.plots import data
from cob_icm_controller.plots.figures import plot_sim


def test_report_of_a_scenario_puts_controllers_side_by_side(tmp_path, capsys):
    """fig8 with paper and sphere: both columns, their metrics, every figure embedded."""
    out = tmp_path / 'rep'
    assert main(['report', 'fig8:paper,sphere', '-o', str(out), '--set', 'k_nu=5']) == 0
    path = capsys.readouterr().out.strip()
    page = Page(Path(path).read_text(encoding='utf-8'))
    assert page.header == ['metric', 'paper', 'sphere']
    # Fig. 7a-8c and the rates per controller, and the side-by-side Fig. 8a
    assert len(page.images) == 2 * len(data.FIG7 + data.FIG8) + 1
    assert all(is_png(img) and len(img) > 5000 for img in page.images)
    base, cc, pc, _ = load_all('cob3')
    cc = dataclasses.replace(cc, gains=dataclasses.replace(cc.gains, k_nu=5.0))
    paper = simulate(make_scenario('fig8'), 'paper', base=base, controller_config=cc,
                     plant_config=pc)
    assert page.table['max_steer_rate'][0] == f'{paper.metrics["max_steer_rate"]:.4g}'
    assert page.table['controller'] == ['paper', 'sphere']
    for name in ('max_steer_rate_worst_wheel', 'p99_steer_rate_worst_wheel',
                 'min_r_IS_controller', 'min_icm_axis_distance_measured'):
        assert all(v not in ('', '—') for v in page.table[name]), name
    text = ''.join(page.text)
    assert f'cob-icm report fig8:paper,sphere -o {out} --set k_nu=5' in text


def test_report_of_a_sim_plot_directory(tmp_path, capsys):
    """A directory of sim --plot: re-drawn from run.npz, the run's metrics in the table."""
    base, cc, pc, _ = load_all('cob3')
    result = simulate(make_scenario('random', 150.0, 2), 'paper', base=base,
                      controller_config=cc, plant_config=pc)
    plot_sim(result, tmp_path / 'run')
    assert main(['report', str(tmp_path / 'run'), '-o', str(tmp_path / 'rep')]) == 0
    page = Page((tmp_path / 'rep' / 'report.html').read_text(encoding='utf-8'))
    assert len(page.images) == len(data.FIG7 + data.FIG9)        # a long run: Fig. 9
    assert page.table['p99_steer_rate'] == [f'{result.metrics["p99_steer_rate"]:.4g}']
    worst = np.abs(result.log.steer_rate_cmd).max(axis=1).max()
    assert page.table['max_steer_rate_worst_wheel'] == [f'{worst:.4g}']
    assert page.table['cycles'] == ['3000']


def test_report_refuses_what_it_cannot_read(tmp_path, capsys):
    """No such scenario or file, an unknown controller, a bad --set: one line, status 1."""
    (tmp_path / 'empty').mkdir()
    for argv in (['nonsense'], ['fig8:nope'], [str(tmp_path / 'empty')],
                 ['fig8', '--set', 'k_nu'], ['fig8', '--set', 'warp=3']):
        assert main(['report', *argv, '-o', str(tmp_path / 'o')]) == 1
        err = capsys.readouterr().err
        assert err.startswith('cob-icm report: error:') and err.count('\n') == 1, err
    assert not (tmp_path / 'o').exists()
