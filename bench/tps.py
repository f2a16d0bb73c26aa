"""ThinPlateSpline vs scipy.interpolate.RBFInterpolator on the author's keyposes.

Both are fitted on the same 16 keyposes with the same kernel (ours "r" = scipy "linear",
degree 1) and timed side by side in one run:

- single point: ``predict_one(p)`` vs ``rbf(p[None])``, median over repeats of the mean time
  of a block of calls, on the same query points;
- batch: points per second of ``predict(P)`` vs ``rbf(P)`` for P of ``--batch`` points.

Writes ``single_point_time_ratio`` (ours / scipy; < 1 is faster) and
``batch_throughput_ratio`` (ours / scipy; > 1 is faster) to the JSON file.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.interpolate import RBFInterpolator

from pipeline.mapping.calibsynth import author_keyposes
from pipeline.mapping.tps import SCIPY_KERNEL, ThinPlateSpline
from pipeline.robot.keyposes import default_robot_keyposes
from study.atomic import write_json


def _per_call(fn, args: list, repeats: int) -> float:
    """Median over ``repeats`` blocks of the mean seconds per call of fn over ``args``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in args:
            fn(a)
        times.append((time.perf_counter() - t0) / len(args))
    return float(np.median(times))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench/results/tps.json"))
    ap.add_argument("--kernel", default="r", help="r | r2logr")
    ap.add_argument("--calls", type=int, default=2000, help="single-point calls per block")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--batch", type=int, default=200_000, help="points per batch call")
    args = ap.parse_args()

    X, Y = author_keyposes(), default_robot_keyposes()
    ours = ThinPlateSpline(args.kernel).fit(X, Y)
    ref = RBFInterpolator(X, Y, kernel=SCIPY_KERNEL[args.kernel], degree=1)
    rng = np.random.default_rng(0)
    queries = X.mean(0) + rng.normal(0, 0.08, (args.calls, 3))
    singles = [q.copy() for q in queries]
    singles_2d = [q[None].copy() for q in queries]
    agree = float(np.abs(ours.predict(queries) - ref(queries)).max())

    # interleave the two so that machine load affects both alike
    t_ours, t_ref = [], []
    for _ in range(args.repeats):
        t_ours.append(_per_call(ours.predict_one, singles, 1))
        t_ref.append(_per_call(ref, singles_2d, 1))
    single_ours, single_ref = float(np.median(t_ours)), float(np.median(t_ref))

    P = X.mean(0) + rng.normal(0, 0.08, (args.batch, 3))
    b_ours, b_ref = [], []
    for _ in range(max(3, args.repeats // 3)):
        t0 = time.perf_counter()
        ours.predict(P)
        b_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref(P)
        b_ref.append(time.perf_counter() - t0)
    thr_ours, thr_ref = args.batch / float(np.median(b_ours)), args.batch / float(np.median(b_ref))

    result = {
        "single_point_time_ratio": single_ours / single_ref,
        "batch_throughput_ratio": thr_ours / thr_ref,
        "single_point_us_ours": single_ours * 1e6,
        "single_point_us_scipy": single_ref * 1e6,
        "batch_points_per_s_ours": thr_ours,
        "batch_points_per_s_scipy": thr_ref,
        "batch_points": args.batch,
        "max_abs_difference_m": agree,
        "kernel": args.kernel,
        "n_keyposes": int(len(X)),
        "numpy": np.__version__, "scipy": scipy.__version__,
        "python": platform.python_version(), "machine": platform.machine(),
    }
    write_json(args.out, result)
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                      for k, v in result.items()}, indent=1))
    print(f"single point: ours {single_ours * 1e6:.2f} us vs scipy {single_ref * 1e6:.2f} us "
          f"(ratio {result['single_point_time_ratio']:.2f}); batch: ours {thr_ours:.3g} "
          f"vs scipy {thr_ref:.3g} points/s (ratio {result['batch_throughput_ratio']:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
