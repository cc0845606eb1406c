"""Speed of the batch path: estimator.replay against the vqf package's offline filter.

Both run on the same data in the same process. Attitude only for both: the DCM with gyro,
accelerometer and magnetometer (and once more with GPS and barometer aiding, which adds
velocity and position), VQF with its 9-axis batch filter (``offlineVQF``, which also runs its
backward pass, and the single forward ``VQF.updateBatch``); and both forward filters once
more with gyro and accelerometer alone (6-axis). Prints IMU samples per second for each and
the ratios, on two data sets of about two million IMU samples:

1. the three BROAD trials (real 9-axis data at 286 Hz, magnetometer at the IMU's rate) tiled,
   or, where BROAD is absent, synthetic motion of the same length; the aided run adds GPS at
   5 Hz and a barometer at 50 Hz;
2. the bench's own streams: the consumer profile's readings of ``bank-45-sustained`` (IMU at
   120 Hz, magnetometer 75 Hz, barometer 50 Hz, GPS 5 Hz) tiled end to end, each copy's clock
   and track carried on from the last, as ``bench run`` passes them to the DCM. VQF gets the
   magnetometer sample-and-held at the IMU's times, as the bench feeds it.

Repeated calls in one process write into the output memory of results already freed
(``estimator.output_memory``), as the calls of a suite or a sweep do; VQF's outputs are new
numpy arrays each time. The first call of the DCM's 9-axis replay and of ``VQF.updateBatch``,
each in a fresh process, is timed before everything else and printed last: what a user
replaying one log pays, in output memory the process has never touched.

Run: .venv/bin/python benchmarks/estimator_vs_vqf.py [--samples 2000000] [--repeat 3] [--cache-dir build/cache]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import estimator
from bench.cache import Cache
from bench.estimators import mag_at_imu_times
from bench.pipeline import get_measurements, get_truth
from bench.scenario import load_scenario, shipped_scenarios_dir
from timing import best_of

BROAD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "broad"


def _data(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, str]:
    files = sorted(BROAD.glob("*.mat"))
    if files:
        import scipy.io as spio

        trials = [spio.loadmat(f) for f in files]
        gyr = np.concatenate([t["imu_gyr"] for t in trials])
        acc = np.concatenate([t["imu_acc"] for t in trials])
        mag = np.concatenate([t["imu_mag"] for t in trials])
        rate = float(np.squeeze(trials[0]["sampling_rate"]))
        reps = -(-n // len(gyr))
        tile = lambda a: np.ascontiguousarray(np.tile(a, (reps, 1))[:n])  # noqa: E731
        return tile(gyr), tile(acc), tile(mag), rate, f"BROAD trials tiled ({len(files)} files)"
    rng = np.random.default_rng(0)
    rate = 286.0
    t = np.arange(n) / rate
    gyr = np.column_stack([np.sin(0.7 * t), np.cos(0.3 * t), 0.5 * np.sin(0.11 * t)]) + 0.01 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, -9.81], (n, 1)) + 0.05 * rng.standard_normal((n, 3))
    mag = np.tile([20.0, 0.0, 45.0], (n, 1)) + 0.3 * rng.standard_normal((n, 3))
    return gyr, acc, mag, rate, "synthetic motion"


def _bench_streams(n: int, cache: Cache) -> dict[str, np.ndarray]:
    """The consumer readings of bank-45-sustained, tiled to at least n IMU samples, by
    ``estimator.replay``'s argument names: each copy's timestamps follow on from the last
    copy's, and its GPS track from where the last one ended, so the estimator sees one long
    flight rather than a jump at each seam."""
    scenario = load_scenario(shipped_scenarios_dir() / "bank-45-sustained.toml")[0]
    truth, key, _ = get_truth(scenario, cache)
    meas = get_measurements(scenario, truth, key, cache)
    reps = -(-n // len(meas.imu_t_s))
    period_s = meas.imu_t_s[-1] - meas.imu_t_s[0] + float(np.median(np.diff(meas.imu_t_s)))
    track_m = meas.gps_pos_ned_m[-1] - meas.gps_pos_ned_m[0] + meas.gps_vel_ned_m_s[-1] * (
        period_s - (meas.gps_t_s[-1] - meas.gps_t_s[0]))

    def times(t: np.ndarray) -> np.ndarray:
        return np.concatenate([t + k * period_s for k in range(reps)])

    def tiled(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.concatenate([a] * reps))

    return {
        "imu_t_s": times(meas.imu_t_s), "gyro_rad_s": tiled(meas.gyro_rad_s), "accel_m_s2": tiled(meas.accel_m_s2),
        "mag_t_s": times(meas.mag_t_s), "mag_uT": tiled(meas.mag_uT),
        "gps_t_s": times(meas.gps_available_t_s),
        "gps_pos_ned_m": np.concatenate([meas.gps_pos_ned_m + k * track_m for k in range(reps)]),
        "gps_vel_ned_m_s": tiled(meas.gps_vel_ned_m_s),
        "baro_t_s": times(meas.baro_t_s), "baro_pressure_pa": tiled(meas.baro_pressure_pa),
    }


def _print(timings: dict[str, float], n: int, ratios: tuple[tuple[str, str], ...]) -> None:
    """Each timing's rate, then the ratio of each (ours, reference) pair."""
    for name, seconds in timings.items():
        print(f"  {name:44s} {n / seconds / 1e6:7.2f} M samples/s  ({seconds * 1e3:7.1f} ms)")
    for ours, ref in ratios:
        print(f"ratio {ours} / {ref}: {timings[ref] / timings[ours]:.1f}x")


def _first_call_s(name: str, n: int) -> float:
    """Wall time (s) of one call, the first of its process, of the DCM's 9-axis replay
    (``dcm``) or ``VQF.updateBatch`` (``vqf``) on the first data set."""
    from vqf import VQF

    gyr, acc, mag, rate, _ = _data(n)
    t_s = np.arange(len(gyr)) / rate
    call = {"dcm": lambda: estimator.replay(t_s, gyr, acc, mag_t_s=t_s, mag_uT=mag),
            "vqf": lambda: VQF(1.0 / rate).updateBatch(gyr, acc, mag)}[name]
    t0 = time.perf_counter()
    call()
    return time.perf_counter() - t0


def _first_calls(n: int) -> dict[str, float]:
    """Each candidate's first call, each in a process of its own."""
    seconds = {}
    for name, label in (("dcm", "estimator.replay, 9-axis, double"), ("vqf", "vqf VQF.updateBatch, 9-axis")):
        out = subprocess.run([sys.executable, __file__, "--samples", str(n), "--first-call", name],
                             check=True, capture_output=True, text=True).stdout
        seconds[label] = float(out.split()[-1])
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2_000_000)
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; the fastest counts")
    parser.add_argument("--cache-dir", type=Path, default=Path("build/cache"), help="where the scenario's flight is cached")
    parser.add_argument("--first-call", choices=("dcm", "vqf"), help=argparse.SUPPRESS)  # one cold call, for _first_calls
    args = parser.parse_args()
    if args.first_call:
        print(_first_call_s(args.first_call, args.samples))
        return

    from vqf import VQF, offlineVQF

    # First, while this process holds little memory: pages it keeps (its inputs, outputs and
    # the output memory waiting for reuse) are pages a fresh process cannot be given, and on
    # a virtual machine the pages it gets instead may be ones the host has still to back,
    # which made the later first calls up to 2.5 times slower than the same call run alone.
    first_calls = _first_calls(args.samples)
    gyr, acc, mag, rate, source = _data(args.samples)
    n = len(gyr)
    t_s = np.arange(n) / rate
    dt = 1.0 / rate
    print(f"{n} samples at {rate:.0f} Hz, {source}; best of {args.repeat}")

    def dcm(precision: str):
        return lambda: estimator.replay(t_s, gyr, acc, mag_t_s=t_s, mag_uT=mag, precision=precision)

    # Full aiding: GPS at 5 Hz (position and velocity, as from a slow straight flight) and a
    # barometer at 50 Hz beside the 9-axis streams, as the bench passes them.
    gps_t = t_s[:: max(1, int(round(rate / 5.0)))]
    gps_vel = np.tile([20.0, 0.0, 0.0], (len(gps_t), 1))
    gps_pos = np.column_stack([20.0 * gps_t, np.zeros(len(gps_t)), np.zeros(len(gps_t))])
    baro_t = t_s[:: max(1, int(round(rate / 50.0)))]
    baro_p = np.full(len(baro_t), 101325.0)

    def dcm_aided(precision: str):
        return lambda: estimator.replay(t_s, gyr, acc, mag_t_s=t_s, mag_uT=mag, gps_t_s=gps_t, gps_pos_ned_m=gps_pos,
                                        gps_vel_ned_m_s=gps_vel, baro_t_s=baro_t, baro_pressure_pa=baro_p,
                                        precision=precision)

    def dcm_6d():
        return estimator.replay(t_s, gyr, acc)

    def vqf_forward():
        return VQF(dt).updateBatch(gyr, acc, mag)

    def vqf_6d():
        return VQF(dt).updateBatch(gyr, acc)

    def vqf_offline():
        return offlineVQF(gyr, acc, mag, dt)

    timings = {
        "estimator.replay, 9-axis, double": best_of(dcm("double"), args.repeat),
        "estimator.replay, 9-axis, single": best_of(dcm("single"), args.repeat),
        "estimator.replay, 6-axis, double": best_of(dcm_6d, args.repeat),
        "estimator.replay, GPS+baro, double": best_of(dcm_aided("double"), args.repeat),
        "estimator.replay, GPS+baro, single": best_of(dcm_aided("single"), args.repeat),
        "vqf VQF.updateBatch, 9-axis": best_of(vqf_forward, args.repeat),
        "vqf offlineVQF, 9-axis": best_of(vqf_offline, args.repeat),
        "vqf VQF.updateBatch, 6-axis": best_of(vqf_6d, args.repeat),
    }
    ours_9d, ours_6d = "estimator.replay, 9-axis, double", "estimator.replay, 6-axis, double"
    _print(timings, n, ((ours_9d, "vqf VQF.updateBatch, 9-axis"), (ours_9d, "vqf offlineVQF, 9-axis"),
                        (ours_6d, "vqf VQF.updateBatch, 6-axis")))

    streams = _bench_streams(args.samples, Cache(args.cache_dir))
    imu_t, gyro, accel = streams.pop("imu_t_s"), streams.pop("gyro_rad_s"), streams.pop("accel_m_s2")
    held_mag = mag_at_imu_times(streams["mag_t_s"], streams["mag_uT"], imu_t)
    bench_dt = float(np.median(np.diff(imu_t)))
    print(f"\n{len(imu_t)} samples of bank-45-sustained's consumer streams at {1 / bench_dt:.0f} Hz, tiled; "
          f"best of {args.repeat}")
    mag = {k: streams[k] for k in ("mag_t_s", "mag_uT")}
    bench_timings = {
        "estimator.replay, bench streams, 9-axis": best_of(lambda: estimator.replay(imu_t, gyro, accel, **mag), args.repeat),
        "estimator.replay, bench streams, GPS+baro": best_of(lambda: estimator.replay(imu_t, gyro, accel, **streams),
                                                             args.repeat),
        "vqf VQF.updateBatch, bench streams, 9-axis": best_of(lambda: VQF(bench_dt).updateBatch(gyro, accel, held_mag),
                                                              args.repeat),
    }
    _print(bench_timings, len(imu_t), (("estimator.replay, bench streams, GPS+baro",
                                        "vqf VQF.updateBatch, bench streams, 9-axis"),))

    print(f"\n{n} samples as above, the first call of each in a fresh process")
    _print(first_calls, n, (("estimator.replay, 9-axis, double", "vqf VQF.updateBatch, 9-axis"),))


if __name__ == "__main__":
    main()
