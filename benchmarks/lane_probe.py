"""Probe: would advancing vehicles in lock-step lanes pay on this machine? (README.md)

Runs the bench mix (ideal navigation, the paper's law on Charlie) through the very step
kernels of the batch, ``W`` vehicles at a time in lock-step: each step of the loop goes
over the ``W`` lanes, loading each vehicle's parameters, state and metrics accumulator
from its row, stepping it and storing it back. Prints ns per vehicle-step for each ``W``
next to the batch's own loop (one vehicle at a time, its state in registers), and checks
that every lane width gives the batch's metrics bit for bit.
"""

import argparse
import json
import time

import numpy as np

from usvgnc._jit import borrowing_kernel, standalone_kernel
from usvgnc._rows import leaf_count, load_row, row_of, store_row
from usvgnc.experiments.batch import _run_rows, build_batch
from usvgnc.experiments.bench import _scenario
from usvgnc.metrics.basic import CONVERGED_Y1_M, accumulate, initial_accumulator
from usvgnc.sim.kernel import after_navigation, ideal_navigation


@borrowing_kernel
def _lanes(picks, param_rows, state_rows, acc_rows, template, acc_template, paths,
           path_index, n_steps, band):
    k_max = 0
    for i in picks:
        k_max = max(k_max, n_steps[i])
    for k in range(k_max):
        for i in picks:
            if k >= n_steps[i]:  # this lane's run is over: masked
                continue
            sp = load_row(param_rows[i], template[0])
            st = load_row(state_rows[i], template[1])
            acc = load_row(acc_rows[i], acc_template)
            truth = ideal_navigation(st.veh, sp.current_n, sp.current_e)
            st, rec = after_navigation(sp, paths[path_index[i]], st, st.nav, truth, truth)
            store_row(st, state_rows[i])
            store_row(accumulate(acc, rec, band), acc_rows[i])


@standalone_kernel
def _run_lanes(width, param_rows, state_rows, acc_rows, template, acc_template, paths,
               path_index, n_steps, band):
    n = param_rows.shape[0]
    for j0 in range(0, n, width):
        _lanes(np.arange(j0, min(n, j0 + width)), param_rows, state_rows, acc_rows, template,
               acc_template, paths, path_index, n_steps, band)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--vehicles", type=int, default=2000)
    ap.add_argument("--widths", type=int, nargs="+", default=[1, 2, 4, 8, 16, 64])
    args = ap.parse_args()
    n = args.vehicles
    batch = build_batch([_scenario(i) for i in range(64)]).take(np.arange(n) % 64)
    (g,) = batch.groups
    band = CONVERGED_Y1_M
    acc0 = initial_accumulator()
    ref = np.empty((n, leaf_count(acc0)))
    steps = float(np.sum(batch.n_steps))

    def batch_loop():
        _run_rows(np.arange(n), g.rows, g.param_rows, g.state_rows, g.template, batch.paths,
                  batch.path_index, batch.n_steps, band, ref)

    def best(fn, repeats=3):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    batch_loop()  # compile / warm
    result = {"batch_loop_ns_per_step": 1e9 * best(batch_loop) / steps}
    for w in args.widths:
        def lanes(w=w):
            st = g.state_rows.copy()
            acc = np.tile(np.array(row_of(acc0)), (n, 1))
            _run_lanes(w, g.param_rows, st, acc, g.template, acc0, batch.paths,
                       batch.path_index, batch.n_steps, band)
            return acc
        acc = lanes()  # compile / warm
        same = np.array_equal(acc, ref, equal_nan=True)
        result[f"lanes_{w}_ns_per_step"] = 1e9 * best(lanes) / steps
        result[f"lanes_{w}_equal_to_batch"] = bool(same)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
