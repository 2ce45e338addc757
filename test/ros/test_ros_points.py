"""Commands of several points through the nodes: the topics give the core's loop."""

from __future__ import annotations

import pytest

from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate
from cob_icm_controller.ros.demo import run_demo


def test_tempo_multi_point_commands_through_fake_base_match_the_core(tmp_path):
    """icm_controller publishes several points a cycle, fake_base follows them: the same
    slip and settling as the core's closed loop (which the wheels agreeing make small).
    """
    result = run_demo('fig8', duration=2.5, controller='tempo', out=tmp_path, fast=True,
                      record=False)
    m = result.metrics
    base, ctrl, plant, _ = load_all(None)
    core = simulate(make_scenario('fig8', 2.5), 'tempo', base=base, controller_config=ctrl,
                    plant_config=plant).metrics
    assert m['cycles'] == core['cycles'] == 50
    for key in ('max_slip', 'rms_slip', 'restricted_settle_time', 'settled_fraction',
                'steer_rate_violations', 'drive_rate_violations', 'max_steer_rate'):
        assert m[key] == pytest.approx(core[key], rel=1e-6, abs=1e-12), key
    assert m['max_slip'] < 1e-3
