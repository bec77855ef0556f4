"""`balance bench sim|train|region|knee`: the engine's benchmarks (the service adds `api` and
`subject-region` to the same group)."""

from __future__ import annotations

import argparse
from typing import Any

from engine.bench import COORDINATORS, bench_knee, bench_region, bench_region_executors, bench_sim, bench_train
from engine.commands.common import JSON_HELP, print_result, ray_cluster
from engine.options import int_range


def add_parsers(sub: Any) -> Any:
    """Add `bench` and its subcommands to the `balance` subcommands `sub`; the bench subcommands' action."""
    bench = sub.add_parser("bench", help="benchmarks").add_subparsers(dest="bench_command", required=True)
    bs = bench.add_parser("sim", help="physics throughput, open and closed loop, one and two cores")
    bs.add_argument("--envs", type=int, default=64, help="environments in the batch")
    bs.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per measurement")
    bs.add_argument(
        "--coordinator", choices=list(COORDINATORS), default="mcn", help="muscle coordination of the closed loop"
    )
    bs.add_argument("--json", action="store_true", help=JSON_HELP)
    bs.set_defaults(fn=cmd_bench_sim)
    bt = bench.add_parser("train", help="training-loop throughput on both cores, with and without MCN updates")
    bt.add_argument(
        "--iterations", type=int_range(1, 1000, "--iterations"), default=5, help="iterations timed, in [1, 1000]"
    )
    bt.add_argument(
        "--envs-per-worker",
        type=int_range(1, 1024, "--envs-per-worker"),
        default=16,
        help="environments per rollout process, in [1, 1024]",
    )
    bt.add_argument("--json", action="store_true", help=JSON_HELP)
    bt.set_defaults(fn=cmd_bench_train)
    br = bench.add_parser("region", help="dense and adaptive region timings, BR margins per second")
    br.add_argument(
        "--controller", default="trained/method1", help="trained/NAME, 'baseline' or 'lqr' (the classical controller)"
    )
    br.add_argument(
        "--trials", type=int_range(50, 10**5, "--trials"), default=1000, help="dense trials, in [50, 100000]"
    )
    br.add_argument("--seed", type=int, default=0, help="seed of the initial states")
    br.add_argument("--adaptive-from", help="an adaptive region.json from this machine, instead of a new search")
    br.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="ray: the same dense trials on the local pool and on Ray (local instances of 1 and 2 CPUs, or --ray)",
    )
    br.add_argument(
        "--ray", metavar="ADDRESS", help="with --executor ray: this cluster instead of local instances (default: unset)"
    )
    br.add_argument("--json", action="store_true", help=JSON_HELP)
    br.set_defaults(fn=cmd_bench_region)
    bk = bench.add_parser("knee", help="hinge knee against OpenSim's moving knee axis, physics steps/s")
    bk.add_argument("--json", action="store_true", help=JSON_HELP)
    bk.set_defaults(fn=cmd_bench_knee)
    return bench


def cmd_bench_sim(args: argparse.Namespace) -> int:
    print_result(bench_sim(args.envs, args.seconds, args.coordinator), args.json)
    return 0


def cmd_bench_train(args: argparse.Namespace) -> int:
    print_result(bench_train(args.iterations, args.envs_per_worker), args.json)
    return 0


def cmd_bench_region(args: argparse.Namespace) -> int:
    """Reads --ray itself (only that flag, not BALANCE_RAY_ADDRESS): run_command leaves this one's cluster unset."""
    if args.executor == "ray":
        cluster = ray_cluster(args, "--ray")  # None: local instances of 1 and 2 CPUs
        print_result(bench_region_executors(args.controller, args.trials, args.seed, cluster), args.json)
    else:
        print_result(bench_region(args.controller, args.trials, args.seed, args.adaptive_from), args.json)
    return 0


def cmd_bench_knee(args: argparse.Namespace) -> int:
    print_result(bench_knee(), args.json)
    return 0
