"""Writing the Rerun recording of a 10-minute flight: target under one second.

Flies the 10-minute flight of ``pipeline_vs_jsbsim.py`` once (JSBSim, 120 Hz: 72,001 truth
and IMU samples), simulates the consumer sensors and runs the DCM estimator with its
per-sample diagnostics, then times, best of N, writing the run's recording
(``write_recording``) and a comparison recording of two estimates (``write_comparison``), and
prints the file sizes. Run: ``.venv/bin/python benchmarks/recording_speed.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import estimator
import sensors
from bench.jsbsim_backend import fly
from bench.scenario import load_scenario
from bench.score import errors_of
from pipeline_vs_jsbsim import SCENARIO
from reports.comparison_recording import write_comparison
from reports.rerun_recording import write_recording
from timing import best_of

TARGET_S = 1.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-rrd-") as tmp:
        tmp = Path(tmp)
        (tmp / "flight.toml").write_text(SCENARIO)
        scenario, _ = load_scenario(tmp / "flight.toml")
        truth = fly(scenario)
        meas = sensors.simulate(truth, scenario.sensors, scenario.meta.seed)
        config = estimator.DcmConfig(mag_declination_rad=meas.meta["mag_declination_rad"])
        est, trace = estimator.replay_with_trace(
            meas.imu_t_s, meas.gyro_rad_s, meas.accel_m_s2, mag_t_s=meas.mag_t_s, mag_uT=meas.mag_uT, config=config
        )
        est = dataclasses.replace(est, **{name: trace[name] for name in estimator.TRACE_NAMES})  # the Estimate's own
        errors = errors_of(truth, est)
        no_mag = estimator.replay(meas.imu_t_s, meas.gyro_rad_s, meas.accel_m_s2, config=config)
        runs = [("dcm", est, errors), ("dcm without mag", no_mag, errors_of(truth, no_mag))]
        run_s = best_of(lambda: write_recording(tmp / "run.rrd", "benchmark dcm", truth, meas, est, errors), args.repeats)
        cmp_s = best_of(lambda: write_comparison(tmp / "compare.rrd", "benchmark", truth, meas, runs), args.repeats)
        run_mb, cmp_mb = ((tmp / f).stat().st_size / 1e6 for f in ("run.rrd", "compare.rrd"))
    duration = truth.t_s[-1] - truth.t_s[0]
    print(f"flight: {duration:.0f} s, {len(truth)} truth samples, {len(meas.imu_t_s)} IMU samples")
    print(f"run recording        : {run_s:6.3f} s  {run_mb:6.1f} MB   (target < {TARGET_S:g} s: {'ok' if run_s < TARGET_S else 'MISSED'})")
    print(f"comparison recording : {cmp_s:6.3f} s  {cmp_mb:6.1f} MB   (two estimates)")


if __name__ == "__main__":
    main()
