"""`balance outcomes`: several controllers' trials on the same initial states, compared state by state."""

from __future__ import annotations

import argparse
from typing import Any

from engine.commands.common import JSON_HELP, UsageError, labelled_paths, print_result
from engine.model.constants import upright_omega


def add_parser(sub: Any) -> None:
    """Add `outcomes` to the `balance` subcommands `sub`."""
    oc = sub.add_parser(
        "outcomes",
        help="several controllers' trials on the same initial states, state by state: recovered by all, by any, "
        "by one and not another, and the failures' XcoM against the LIP limits",
    )
    oc.add_argument(
        "--trials", action="append", required=True, help="LABEL=DIR/trials.csv (repeatable; matched sampling)"
    )
    oc.add_argument("--json", action="store_true", help=JSON_HELP)
    oc.set_defaults(fn=cmd_outcomes)


def cmd_outcomes(args: argparse.Namespace) -> int:
    # region geometry: see engine.commands.common
    from engine.analyses.outcomes import outcome_overlap
    from engine.region.run import read_trials_csv

    paths = labelled_paths(args.trials, "--trials", "DIR/trials.csv")
    for label, path in paths.items():
        if not path.is_file():
            raise UsageError(f"--trials {label}: {path} is not a file")
    try:
        result = outcome_overlap({label: read_trials_csv(path) for label, path in paths.items()}, upright_omega())
    except ValueError as e:
        raise UsageError(str(e)) from None
    print_result(result, args.json)
    return 0
