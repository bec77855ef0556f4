"""`balance dose-response`: BR area against strength, beside Pai and Patton (1997)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from engine.commands.common import JSON_HELP, print_result, print_stderr
from engine.options import int_range


def add_parser(sub: Any) -> None:
    """Add `dose-response` to the `balance` subcommands `sub`."""
    dr = sub.add_parser(
        "dose-response",
        help="BR area against strength (100%% to 30%%) for all muscles, the plantarflexors and the dorsiflexors, "
        "beside Pai and Patton (1997)",
    )
    dr.add_argument("--controller", default="trained/method1", help="trained/NAME (default: trained/method1)")
    dr.add_argument("--trials", type=int_range(10, 100_000, "--trials"), default=500, help="per region (default: 500)")
    dr.add_argument("--seed", type=int, default=0, help="seed of the initial states (default: 0)")
    dr.add_argument("--workers", type=int_range(1, 64, "--workers"), default=2, help="processes (default: 2)")
    dr.add_argument("--out", required=True, help="output directory (dose_response.json)")
    dr.add_argument("--json", action="store_true", help=JSON_HELP)
    dr.set_defaults(fn=cmd_dose_response)


def cmd_dose_response(args: argparse.Namespace) -> int:
    # region geometry: see engine.commands.common
    from engine.analyses.dose_response import dose_response, write_dose_response

    result = dose_response(args.controller, args.trials, args.seed, args.workers, progress=print_stderr)
    out = Path(args.out)
    write_dose_response(out, result)
    print_result({"out": str(out), "shrink_onset": result["shrink_onset"]}, args.json)
    return 0
