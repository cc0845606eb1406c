"""BROAD trials replayed: frames, units and timing checked against physical facts, and the
benchmark's own metric on a real estimator."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.replay_backend import NED_FROM_ENU, broad_errors_deg, load_broad
from bench.score import reference_valid
from bench.score import errors_of, score
from contracts import GRAVITY_M_S2, Measurements, Truth

from replay_data import TRIALS, broad

UNDISTURBED = TRIALS[:2]


def _rest(meas: Measurements, truth: Truth) -> np.ndarray:
    """IMU samples at rest before the first movement phase: still gyro, reference present."""
    before = meas.imu_t_s < truth.meta["phases"][0]["start_s"] - 1.0
    still = np.linalg.norm(meas.gyro_rad_s, axis=1) < 0.02
    return before & still & reference_valid(truth, meas.imu_t_s)


def _ref_at(truth: Truth, t_s: np.ndarray) -> np.ndarray:
    from bench.score import truth_rotations_at

    return truth_rotations_at(truth, t_s)


@pytest.mark.parametrize("name", TRIALS)
def test_trial_loads_with_its_phases_and_labels(name):
    truth, meas = broad(name)
    rate = truth.meta["rate_hz"]
    assert rate == pytest.approx(285.714, abs=0.01)
    # one IMU sample per 1/rate s, strictly increasing; the reference a subset of those times
    assert np.all(np.diff(meas.imu_t_s) > 0)
    assert np.allclose(np.diff(meas.imu_t_s), 1 / rate)
    assert np.all(np.diff(truth.t_s) > 0)
    assert truth.t_s[0] <= meas.imu_t_s[0] and truth.t_s[-1] >= meas.imu_t_s[-1]
    phases = truth.meta["phases"]
    assert phases and all(p["name"] == f"movement-{i + 1}" for i, p in enumerate(phases))
    assert truth.meta["reference_kind"] == "optical motion capture"
    assert "lat_deg" in truth.meta["not_measured"] and np.isnan(truth.lat_deg).all()
    assert np.isnan(meas.injected_gyro_bias_rad_s).all() and meas.meta["injected_known"] is False
    assert len(meas.gps_t_s) == 0 and meas.gps_pos_ned_m.shape == (0, 3) and len(meas.baro_t_s) == 0
    assert meas.meta["mag_declination_rad"] == 0.0
    # the missing reference samples are exactly the listed gaps
    t_all = meas.imu_t_s
    has_row = np.isin(np.round(t_all * rate), np.round(truth.t_s * rate))
    valid = reference_valid(truth, t_all)
    assert np.array_equal(valid, has_row & valid) and (~valid).sum() == truth.meta["reference_missing_samples"]


@pytest.mark.parametrize("name", TRIALS)
def test_accelerometer_reads_one_g_at_rest_along_the_references_up(name):
    truth, meas = broad(name)
    rest = _rest(meas, truth)
    assert rest.sum() > 1000
    f = meas.accel_m_s2[rest]
    # 1.5 %: a MEMS accelerometer's scale-factor tolerance (measured 0.1..0.9 %)
    assert np.linalg.norm(f, axis=1).mean() == pytest.approx(GRAVITY_M_S2, rel=0.015)
    # in NED, specific force at rest points up: (0, 0, -g). This checks the ENU -> NED mapping
    # and that the reference is the IMU's own axes' attitude (1.5 deg: BROAD's
    # IMU-to-marker alignment is within about a degree).
    f_ned = np.einsum("nij,nj->ni", _ref_at(truth, meas.imu_t_s[rest]), f).mean(axis=0)
    tilt = np.degrees(np.arccos(-f_ned[2] / np.linalg.norm(f_ned)))
    assert tilt < 1.5, tilt


@pytest.mark.parametrize("name", UNDISTURBED)
def test_field_is_steady_and_points_to_the_references_north(name):
    truth, meas = broad(name)
    mag = np.linalg.norm(meas.mag_uT, axis=1)
    # undisturbed trials: |B| varies by a few percent as the hand moves (residual calibration)
    assert mag.std() / mag.mean() < 0.05
    assert 35 < mag.mean() < 55  # Berlin: about 50 uT, less indoors
    rest = _rest(meas, truth)
    b = np.einsum("nij,nj->ni", _ref_at(truth, meas.imu_t_s[rest]), meas.mag_uT[rest]).mean(axis=0)
    # BROAD's reference north is magnetic north: the horizontal field points along it
    assert abs(np.degrees(np.arctan2(b[1], b[0]))) < 3.0
    field = np.array(meas.meta["earth_field_ned_uT"])  # from the sensors alone, east = 0
    assert field[1] == 0.0 and np.linalg.norm(field) == pytest.approx(np.linalg.norm(b), rel=0.03)
    assert np.degrees(np.arctan2(field[2], field[0])) == pytest.approx(np.degrees(np.arctan2(b[2], np.hypot(b[0], b[1]))), abs=1.5)


@pytest.mark.parametrize("name", TRIALS)
def test_gyro_integrates_to_the_references_rotation(name):
    """One-second windows every 2 s of the movement phase: the gyro, integrated from the
    reference's attitude, lands where the reference does. A wrong body axis or a time shift
    would miss by about the whole rotation; scale-factor error, marker jitter and the fast
    trials' rates leave a few percent (measured median 1..3 %, 0.8..2.8 deg)."""
    truth, meas = broad(name)
    rate, phase = truth.meta["rate_hz"], truth.meta["phases"][0]
    valid = reference_valid(truth, meas.imu_t_s)
    n = int(rate)
    starts = [int(np.searchsorted(meas.imu_t_s, t)) for t in np.arange(phase["start_s"] + 1.0, phase["end_s"] - 2.0, 2.0)]
    starts = np.array([i for i in starts if valid[i : i + n + 1].all()])
    ends = starts + n
    R0, R1 = np.split(_ref_at(truth, meas.imu_t_s[np.concatenate([starts, ends])]), 2)
    R = R0
    dt = np.diff(meas.imu_t_s)
    for k in range(n):  # all windows at once, one sample a step
        R = R @ Rotation.from_rotvec(meas.gyro_rad_s[starts + k] * dt[starts + k, None]).as_matrix()
    miss = np.degrees(Rotation.from_matrix(np.swapaxes(R, 1, 2) @ R1).magnitude())
    turned = np.degrees(Rotation.from_matrix(np.swapaxes(R0, 1, 2) @ R1).magnitude())
    assert len(miss) > 40 and (turned > 20).sum() > 20
    assert np.median(miss[turned > 20] / turned[turned > 20]) < 0.05
    assert np.median(miss) < 4.0


def test_dcm_scores_like_the_benchmark_on_trial_01():
    from bench.estimators import resolve

    truth, meas = broad(TRIALS[0])
    est = resolve("dcm")[1](meas)
    e = broad_errors_deg(truth, est)
    # measured 1.61 total (1.24 heading, 1.02 inclination), as benchmarks/broad_accuracy.py
    # prints; 2.5 deg leaves room for tuning while failing a broken frame mapping (tens of
    # degrees)
    assert e["total"] < 2.5 and e["inclination"] < 1.5, e
    assert e["samples"] > 30000
    # the pipeline's own scoring runs on the same data unchanged; its movement phase agrees
    # with BROAD's figure (it interpolates across the occlusions instead of skipping them)
    s = score(truth, meas, est, errors_of(truth, est))
    assert s["phases.movement-1.total_rms_deg"] == pytest.approx(e["total"], abs=0.2)
    assert np.isfinite(s["total_rms_deg"])


def test_reference_filter_aligns_its_frame_on_broad():
    from bench.estimators import resolve

    truth, meas = broad(TRIALS[0])
    e = broad_errors_deg(truth, resolve("vqf")[1](meas))
    assert e["total"] < 4.0, e  # measured 1.99: the field from the sensors aligns VQF's north


def test_heading_offset_removal_only_lowers_the_heading_part():
    from bench.estimators import resolve

    truth, meas = broad(TRIALS[0])
    est = resolve("vqf")[1](meas)
    e, e0 = broad_errors_deg(truth, est), broad_errors_deg(truth, est, remove_heading_offset=True)
    assert e0["heading"] < e["heading"] and e0["inclination"] == pytest.approx(e["inclination"], abs=1e-9)


def test_contracts_round_trip_and_rerun_recording(tmp_path):
    """What the pipeline does with a run: cache the contracts, write the Rerun recording."""
    from bench.estimators import resolve
    from bench.replay_backend import crop
    from reports.rerun_recording import write_recording

    truth, meas = crop(*broad(TRIALS[0]), 0.0, 40.0)
    assert Truth.load(truth.save(tmp_path / "t.npz")).meta == truth.meta
    again = Measurements.load(meas.save(tmp_path / "m.npz"))
    assert np.array_equal(again.gyro_rad_s, meas.gyro_rad_s)
    est = resolve("dcm")[1](meas)
    path = write_recording(tmp_path / "run.rrd", "broad-01 dcm", truth, meas, est, errors_of(truth, est))
    assert path.stat().st_size > 10_000


def test_synthetic_trial_maps_enu_to_ned(tmp_path):
    """No data needed: a still IMU whose axes are ENU (identity reference), z up."""
    import scipy.io as spio

    n, rate = 400, 100.0
    q = np.tile([1.0, 0, 0, 0], (n, 1))
    q[:5] = np.nan  # the reference starts late: held back to t = 0, listed as a gap
    spio.savemat(tmp_path / "t.mat", {
        "imu_gyr": np.zeros((n, 3)), "imu_acc": np.tile([0, 0, GRAVITY_M_S2], (n, 1)),
        "imu_mag": np.tile([0.0, 20.0, -40.0], (n, 1)), "opt_quat": q, "opt_pos": np.tile([1.0, 2.0, 3.0], (n, 1)),
        "sampling_rate": rate, "movement": np.r_[np.zeros(100), np.ones(200), np.zeros(100)][:, None],
    })
    truth, meas = load_broad(tmp_path / "t.mat")
    assert np.allclose(truth.R_body_to_ned, NED_FROM_ENU)
    assert np.allclose(truth.R_body_to_ned[0] @ meas.accel_m_s2[0], [0, 0, -GRAVITY_M_S2])  # up, in NED
    assert np.allclose(truth.pos_ned_m[-1], [2.0, 1.0, -3.0])
    assert np.allclose(meas.meta["earth_field_ned_uT"], [20.0, 0.0, 40.0])  # north and down
    assert truth.meta["phases"] == [{"name": "movement-1", "start_s": 1.0, "end_s": 2.99}]
    assert truth.meta["reference_gaps_s"] == [[0.0, 0.04]] and truth.meta["reference_held_at_ends"] == ["start"]
    assert truth.t_s[0] == 0.0 and len(meas.imu_t_s) == n
