"""The comparison recording: two estimates of one flight overlaid, with the difference drawn."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.score import errors_of
from report_helpers import assert_blueprint, recording_entities, synthetic_run, with_heading_error
from reports.comparison_recording import entity_names, write_comparison


def test_baseline_and_candidate_overlaid_in_one_recording(tmp_path, synthetic):
    truth, meas, base, base_errors = synthetic
    cand = with_heading_error(base, 1.5)
    path = write_comparison(tmp_path / "compare.rrd", "synthetic seed 1", truth, meas,
                            [("dcm", base, base_errors), ("dcm:gravity_kp_per_s=0.02", cand, errors_of(truth, cand))])
    entities = recording_entities(path)
    cand_key = "dcm_gravity_kp_per_s_0.02"
    expected = ["/world/truth/body", "/world/gps", "/world/dcm/body", f"/world/{cand_key}/body",
                f"/errors/delta/{cand_key}", "/euler/yaw/truth", "/gyro_bias/x/injected", "/phases", "/info",
                "/sensors/gyro"]
    for key in ("dcm", cand_key):
        expected += [f"/errors/{part}/{key}" for part in ("total", "inclination", "heading")]
        expected += [f"/euler/{a}/{key}" for a in ("roll", "pitch", "yaw")]
        expected += [f"/gyro_bias/{a}/{key}" for a in ("x", "y", "z")]
    missing = [e for e in expected if e not in entities]
    assert not missing, f"missing: {missing}"
    assert "/errors/delta/dcm" not in entities, "the reference has no delta to itself"
    assert_blueprint(entities)


def test_aided_runs_overlay_position_error_and_accelerometer_offset(tmp_path):
    """Where the runs give a position and learn the accelerometer's offset, the comparison
    overlays their horizontal position errors and offsets (beside the injected one); a run
    without either draws none of its own."""
    truth, meas, aided, errors = synthetic_run(10.0, 100.0, with_position=True)
    aided = dataclasses.replace(aided, accel_offset_m_s2=np.full((len(aided), 3), 0.05))
    bare = dataclasses.replace(aided, pos_ned_m=None, accel_offset_m_s2=None)
    entities = recording_entities(write_comparison(tmp_path / "c.rrd", "aided", truth, meas,
                                                   [("aided", aided, errors), ("bare", bare, errors)]))
    expected = ["/navigation_errors/position/aided", "/accel_offset/x/injected", "/accel_offset/z/aided"]
    assert not [e for e in expected if e not in entities], entities
    assert "/navigation_errors/position/bare" not in entities and "/accel_offset/x/bare" not in entities


def test_labels_become_unique_path_safe_names():
    assert entity_names(["dcm", "dcm", "a/b c", "truth", ""]) == ["dcm", "dcm_2", "a_b_c", "run_truth", "run"]


def test_nothing_to_compare_is_refused(tmp_path, synthetic):
    truth, meas, _, _ = synthetic
    with pytest.raises(ValueError, match="no runs"):
        write_comparison(tmp_path / "c.rrd", "x", truth, meas, [])
