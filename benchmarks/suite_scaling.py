"""Suite throughput on one worker and on two, side by side in one run.

The same suite (four shipped scenarios x N seeds, DCM and VQF) is run from an empty cache and
results folder with one worker, then with two; each run flies its own Truth. Once scoring
only, once writing every run's recording (about 9 MB per estimator and run here). The target
is at least 1.8x the throughput on two workers.

Each configuration runs ``--repeats`` times, one worker and two interleaved, and the best time
counts (other work on the machine only ever adds time); the spread is printed beside it.
Before each pair the same fixed pure-Python work runs on one process and on two: the
machine's own ceiling at that moment. A speed-up below 1.8x beside a ceiling well below 2x
means the machine was busy, not that the suite scales badly; run it on an idle machine.

The CPU-seconds beside each time are the workers' own: equal for one and two workers, they
say the two did the same work, and that time lost on two workers went to other processes or
to waiting for the disk, not to extra work. One worker writing recordings keeps more than one core busy: the Rerun SDK
encodes and writes each .rrd on its own thread (``file_writer``) while the worker goes on, so
two such workers on a two-core machine cannot reach 2x (at most 2 / the cores one keeps busy).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from bench.scenario import shipped_scenarios_dir
from bench.suite import plan, run_suite

SCENARIOS = ("smoke-short", "bank-30-sustained", "s-turns", "doublets-sweep")
CEILING_LOOPS = 2_000_000  # about 0.05 s of pure Python per chunk


def _spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i
    return total


def _ceiling() -> float:
    """How much faster two processes do eight chunks of pure-Python work than one does."""
    walls = []
    for workers in (1, 2):
        with ProcessPoolExecutor(workers) as pool:
            list(pool.map(_spin, [1] * workers))  # the workers exist before the clock starts
            t = time.perf_counter()
            list(pool.map(_spin, [CEILING_LOOPS] * 8))
            walls.append(time.perf_counter() - t)
    return walls[0] / walls[1]


def _timed(workers: int, seeds: int, record: bool) -> tuple[float, int, float]:
    """Wall time, runs, and the cores the workers kept busy on average (their CPU time / wall)."""
    paths = [shipped_scenarios_dir() / f"{name}.toml" for name in SCENARIOS]
    with tempfile.TemporaryDirectory(prefix="bench-scaling-") as tmp:
        out = Path(tmp) / "out"
        tasks, _ = plan(paths, seeds, ("dcm", "vqf"), out, record=record)
        t, c0 = time.perf_counter(), os.times()
        run_suite(tasks, out, Path(tmp) / "cache", workers=workers, progress=False)
        wall, c1 = time.perf_counter() - t, os.times()
    cpu = (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    return wall, len(tasks), cpu / wall


def _spread(values: list[float], unit: str) -> str:
    return f"{min(values):.2f}{unit}" if len(values) == 1 else f"{min(values):.2f}-{max(values):.2f}{unit}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3, help="runs of each configuration; the best counts")
    args = parser.parse_args()
    print(f"suite of {len(SCENARIOS)} scenarios x {args.seeds} seeds, dcm + vqf, flights included; "
          f"best of {args.repeats}, one worker and two interleaved")
    ceilings = []
    for record in (False, True):
        runs: dict[int, list[tuple[float, int, float]]] = {1: [], 2: []}
        for _ in range(args.repeats):
            ceilings.append(_ceiling())
            for workers in (1, 2):
                runs[workers].append(_timed(workers, args.seeds, record))
        best = {w: min(r) for w, r in runs.items()}
        n = best[1][1]
        what = "with recordings (.rrd written)" if record else "scores only (--no-recordings)"
        print(f"{what}: {n} runs")
        for w in (1, 2):
            wall, _, busy = best[w]
            walls = [r[0] for r in runs[w]]
            print(f"  {w} worker{'s' if w > 1 else ' '}: {wall:6.2f} s best ({_spread(walls, ' s')})  "
                  f"{n / wall:6.2f} runs/s  ({busy:.2f} cores busy, {busy * wall:.1f} CPU-s)")
        pairs = [one[0] / two[0] for one, two in zip(runs[1], runs[2])]
        print(f"  speed-up : {best[1][0] / best[2][0]:6.2f}x best against best; {_spread(pairs, 'x')} per pair   (target >= 1.8x)")
    print(f"machine ceiling, pure Python on 1 and 2 processes before each pair: {_spread(ceilings, 'x')} (an idle machine: 2x)")


if __name__ == "__main__":
    main()
