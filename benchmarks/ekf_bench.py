"""Throughput of the closed loop with EKF navigation (vehicle-steps/s) and the cost of the
parts of one step (ns); see README.md.

The batch is the mix of ``usvgnc bench`` (the paper's law on Charlie approaching the bell
path, 300 s at dt = 0.1 s) on the filter's estimates from the default sensors (1 Hz GPS,
10 Hz compass and gyro), each vehicle with its own noise seed; the ideal-navigation batch
of the same mix is timed alongside for reference.

    python benchmarks/ekf_bench.py --vehicles 1000 10000 --threads 1 2
"""

import argparse
import json

import numba

from usvgnc.experiments.bench import batch_steps_per_s, ekf_breakdown


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, nargs="+", default=[1000])
    ap.add_argument("--threads", type=int, nargs="+",
                    default=sorted({1, numba.config.NUMBA_NUM_THREADS}))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rows = {}
    for n in args.vehicles:
        for t in args.threads:
            rows[f"batch_ekf_{n}_{t}thread_steps_per_s"] = batch_steps_per_s(
                n, t, args.repeats, ekf=True)
            rows[f"batch_ideal_{n}_{t}thread_steps_per_s"] = batch_steps_per_s(
                n, t, args.repeats)
    rows.update({f"ekf_{k}": v for k, v in ekf_breakdown(args.repeats).items()})
    print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
