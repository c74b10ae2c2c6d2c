"""Latency of the real-time loop at several rates (step and guidance p50/p99, deadlines
missed); see README.md."""

import argparse
import json

from usvgnc.runtime.bench import runtime_latency


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rates", type=float, nargs="+", default=[10.0, 100.0], help="Hz")
    ap.add_argument("--duration", type=float, default=10.0, help="s of real time per rate")
    ap.add_argument("--law", default="lapierre")
    ap.add_argument("--no-log", action="store_true", help="without the MCAP log")
    args = ap.parse_args()
    print(json.dumps(runtime_latency(args.rates, args.duration, args.law, not args.no_log),
                     indent=2))


if __name__ == "__main__":
    main()
