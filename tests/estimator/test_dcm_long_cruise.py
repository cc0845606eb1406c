"""Ten minutes of JSBSim cruise with heading changes, ideal sensors: what the GPS-aided DCM
must end with is the truth, with no offset learnt from nothing."""

from __future__ import annotations

import numpy as np

import sensors
from bench.estimators import run_dcm
from bench.jsbsim_backend import fly
from bench.scenario import parse_scenario
from bench.score import errors_of

CRUISE_TOML = """
[meta]
name = "cruise-heading-changes"
duration_s = 600
seed = 3

[initial]
lat_deg = 47.40
lon_deg = 8.55
alt_m = 1200
airspeed_m_s = 50
heading_deg = 0

[[timeline]]
t_s = 60
do = "turn_to"
heading_deg = 60

[[timeline]]
t_s = 240
do = "turn_to"
heading_deg = 120

[[timeline]]
t_s = 420
do = "turn_to"
heading_deg = 180

[sensors]
profile = "ideal"
"""


def test_no_lateral_offset_or_tilt_grows_in_a_long_cruise():
    """The Cessna's cruise has a small steady sideslip and roll trim, its heading changes
    turns a little. Learnt across the specific force as well, the lateral offset and the
    roll drifted together, unseen by every reference: 0.11 m/s^2 and 0.6 deg after 9 minutes
    here (0.5 m/s^2 and 3 deg in the 30-minute endurance flight)."""
    scenario = parse_scenario(CRUISE_TOML, "cruise-heading-changes.toml")
    truth = fly(scenario)
    meas = sensors.simulate(truth, scenario.sensors, scenario.meta.seed)
    est = run_dcm(meas)
    incl_deg = np.degrees(errors_of(truth, est).inclination_rad)
    late, last = meas.imu_t_s > 300.0, meas.imu_t_s > 540.0
    # ideal sensors: what is left is the loops' response to the flight's accelerations, 0.04
    # deg RMS (0.18 at a turn's entry); the drift above was 0.44 deg RMS, 0.67 at the end
    assert np.sqrt(np.mean(incl_deg[late] ** 2)) < 0.1 and incl_deg[last].mean() < 0.1
    # nothing to learn across the specific force (0.13 m/s^2 with the drift)
    assert np.abs(est.accel_offset_m_s2[late, :2]).max() < 0.005
