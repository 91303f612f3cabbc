"""The ``jackdem`` command line.

Sub-commands grow with the package; each prints ``--help`` with its defaults.
"""
from __future__ import annotations

import argparse
import json
import sys


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _cmd_bench(args) -> int:
    import numba

    from dem.bench import run_benchmark

    if args.threads is not None and args.threads > numba.config.NUMBA_NUM_THREADS:
        print(f"jackdem bench: --threads {args.threads} exceeds the "
              f"{numba.config.NUMBA_NUM_THREADS} available", file=sys.stderr)
        return 2
    result = run_benchmark(args.particles, args.steps, threads=args.threads, seed=args.seed)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{result['particles']} discs, {result['steps']} steps, {result['threads']} "
              f"thread(s): {result['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s "
              f"({result['seconds']:.2f} s, {result['contacts_per_particle']:.2f} contacts "
              f"per disc, {result['rebuilds']} list rebuilds)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jackdem",
        description="Calibration-first 2D DEM workflow for jacked open-ended piles "
                    "(Wang et al., Buildings 2022, 12(11), 2022).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench = sub.add_parser(
        "bench", help="measure DEM throughput (particle-steps per second)",
        description="Time the DEM core on a dense polydisperse packing (diameters within "
                    "±5 %% of the mean) deformed in pure shear, so neighbour lists are "
                    "rebuilt; linear law with friction, shear history and rotation on. "
                    "JIT compilation is excluded from the timing.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    bench.add_argument("--particles", type=_positive_int, default=20_000, help="number of discs")
    bench.add_argument("--steps", type=_positive_int, default=2_000, help="timed steps")
    bench.add_argument("--threads", type=_positive_int, default=None,
                       help="numba threads (default: all cores)")
    bench.add_argument("--seed", type=int, default=0, help="random seed for the radii")
    bench.add_argument("--json", action="store_true", help="print the result as JSON")
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
