"""Batch-size sweep of the closed-loop throughput (vehicle-steps/s); see README.md."""

import argparse
import json

import numba

from usvgnc.experiments.bench import batch_steps_per_s, path_length_ratio, single_steps_per_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--vehicles", type=int, nargs="+", default=[1, 100, 10_000])
    args = ap.parse_args()
    rows = {"single_steps_per_s": single_steps_per_s()}
    for n in args.vehicles:
        rows[f"batch_{n}_1thread_steps_per_s"] = batch_steps_per_s(n, 1)
        rows[f"batch_{n}_all_cores_steps_per_s"] = batch_steps_per_s(
            n, numba.config.NUMBA_NUM_THREADS)
    rows.update(path_length_ratio())
    print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
