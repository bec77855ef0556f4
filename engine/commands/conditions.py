"""`balance conditions`: one patient condition's regions over the healthy one (the paper's Figures 11 and 12)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from engine.commands.common import JSON_HELP, UsageError, labelled_paths, print_result


def add_parser(sub: Any) -> None:
    """Add `conditions` to the `balance` subcommands `sub`."""
    cd = sub.add_parser(
        "conditions",
        help="one patient condition's regions over the healthy one (the paper's Figures 11 and 12): areas, reach, "
        "where the region is lost, IoU with the retrained controller",
    )
    cd.add_argument(
        "--region", action="append", required=True, help="LABEL=DIR/region.json (repeatable; dense, matched sampling)"
    )
    cd.add_argument("--healthy", required=True, help="label of the healthy reference region")
    cd.add_argument("--retrained", help="label of the controller retrained on the condition (IoU against it)")
    cd.add_argument("--title", required=True, help="page title, e.g. 'All muscles 30%% weaker'")
    cd.add_argument("--out", required=True, help="output directory (condition.json, condition.md)")
    cd.add_argument("--json", action="store_true", help=JSON_HELP)
    cd.set_defaults(fn=cmd_conditions)


def cmd_conditions(args: argparse.Namespace) -> int:
    # region geometry: see engine.commands.common
    from engine.analyses.conditions import condition_result, read_region, write_condition

    regions = {label: read_region(path) for label, path in labelled_paths(args.region).items()}
    healthy, retrained = (label.replace("_", " ") if label else None for label in (args.healthy, args.retrained))
    for flag, label in (("--healthy", healthy), ("--retrained", retrained)):
        if label is not None and label not in regions:
            raise UsageError(f"{flag} {label}: not one of the --region labels ({', '.join(regions)})")
    try:
        result = condition_result(args.title, regions, healthy, retrained)
    except ValueError as e:
        raise UsageError(str(e)) from None
    paths = write_condition(Path(args.out), result, labelled_paths(args.region))
    print_result({"rows": result["rows"], **{k: str(v) for k, v in paths.items()}}, args.json)
    return 0
