"""Error attribution on a real flight: each source does what its physics says it should."""

from __future__ import annotations

import pytest

from bench.attribution import SHOWN, attribute, format_attribution
from bench.cache import Cache
from bench.pipeline import run_scenario
from bench.scenario import shipped_scenarios_dir


def test_sources_act_where_their_physics_says(tmp_path):
    a = attribute(shipped_scenarios_dir() / "smoke-short.toml", "dcm-no-gps", seeds=2, cache=Cache(tmp_path))
    # a magnetometer's hard iron corrupts heading only: the DCM's heading correction acts
    # about the earth vertical, so inclination moves by well under a tenth of a degree
    hard = a.added["hard iron"]
    assert hard["heading_rms_deg"] > 0.5 and abs(hard["inclination_rms_deg"]) < 0.1
    # an accelerometer offset b tilts the gravity reference by about b / g
    assert a.added["accel offset"]["inclination_rms_deg"] > 0.3
    # without GPS and barometer streams, their errors cannot change the attitude
    for source in ("GPS latency", "GPS noise", "baro drift", "baro noise"):
        assert all(abs(v) < 1e-9 for v in a.added[source].values()), source
    text = format_attribution(a)
    assert "(all sources off)" in text and "hard iron" in text
    assert a.shown == SHOWN, "an estimator without position shows the attitude only"


def test_navigating_estimator_shows_position_and_outage_drift(tmp_path):
    """With GPS aiding and a GPS outage, attribution also splits the position RMS and the
    drift at the outage's end: with every source off the position error is the estimator's
    own (under 0.5 m), and the GPS receiver's noise adds to the position RMS."""
    scenario = tmp_path / "outage.toml"
    scenario.write_text((shipped_scenarios_dir() / "smoke-short.toml").read_text() + "\n[sensors]\ngps_outages = [[10.0, 16.0]]\n")
    a = attribute(scenario, "dcm", seeds=1, cache=Cache(tmp_path / "cache"))
    drift = "phases.gps-outage.pos_horizontal_error_end_m"
    assert a.shown == (*SHOWN, "pos_horizontal_rms_m", drift)
    assert a.all_off["pos_horizontal_rms_m"] < 0.5 and a.all_off[drift] < 0.5
    assert a.added["GPS noise"]["pos_horizontal_rms_m"] > 0.2
    assert "gps-outage drift_m" in format_attribution(a)


def test_a_unit_calibrated_on_the_rig_is_attributed_as_it_is_run(tmp_path):
    """calibration = "rig": each unit of the attribution is calibrated on the rig as ``bench
    run`` calibrates the scenario's own, so the all-on row is the run's score, and what the
    compass and accelerometer calibrations remove adds next to nothing."""
    scenario = tmp_path / "rig.toml"
    scenario.write_text((shipped_scenarios_dir() / "smoke-short.toml").read_text() + '\n[sensors]\ncalibration = "rig"\n')
    cache = Cache(tmp_path / "cache")
    a = attribute(scenario, "dcm-no-gps", seeds=1, cache=cache)
    run = run_scenario(scenario, None, cache, ("dcm-no-gps",), record=False)
    assert a.all_on == pytest.approx({k: run.runs[0].scores.values[k] for k in a.shown}, rel=1e-12)
    # uncalibrated, hard iron costs degrees of heading and the offset b / g of tilt (above);
    # the rig's fits leave under 1 % of the iron and a few hundredths of a mg of offset
    assert abs(a.added["hard iron"]["heading_rms_deg"]) < 0.05
    assert abs(a.added["accel offset"]["inclination_rms_deg"]) < 0.02
