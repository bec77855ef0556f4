"""`balance`: the engine's command line (app/cli.py adds the service's commands to it)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from engine.bench import COORDINATORS
from engine.learn.config import PPOConfig, TrainConfig
from engine.options import add_flags, float_range, from_flags, int_range
from engine.sim.config import EnvConfig
from engine.sim.profiles import ProfileDistribution
from engine.sim.rewards import RewardConfig

TRAIN_TASK_FLAGS = ("pelvis_joint", "kp", "kv", "symmetric_action", "target_smoothing_s")
"""The EnvConfig fields `balance train` takes as flags (with every RewardConfig field)."""
TRAIN_PPO_FLAGS = (
    "gamma",
    "gae_lambda",
    "learning_rate",
    "final_learning_rate",
    "minibatch_size",
    "transitions_per_iteration",
    "epochs",
    "clip",
    "entropy_coef",
    "min_std",
)
"""The PPOConfig fields `balance train` takes as flags: the network's shape and action scaling stay fixed, so
that `--init-from` can load any shipped controller."""


def _print(payload: object, as_json: bool) -> None:
    print(json.dumps(payload, indent=2) if as_json else "\n".join(text_lines(payload)))


def text_lines(value: object, indent: int = 0) -> list[str]:
    """A result as indented `key: value` lines: nested mappings indented, lists of numbers on one line,
    floats to 6 significant digits, None as "-"."""
    pad = "  " * indent
    if isinstance(value, dict):
        lines = []
        for key, item in value.items():
            if (isinstance(item, dict) and item) or (isinstance(item, list) and any(isinstance(i, dict) for i in item)):
                lines += [f"{pad}{key}:", *text_lines(item, indent + 1)]
            else:
                lines.append(f"{pad}{key}: {_scalar(item)}")
        return lines
    if isinstance(value, list) and any(isinstance(i, dict) for i in value):
        return [line for item in value for line in (f"{pad}-", *text_lines(item, indent + 1))]
    return [f"{pad}{_scalar(value)}"]


def _scalar(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return ", ".join(_scalar(v) for v in value) or "-"
    if isinstance(value, dict):
        return "-"
    return str(value)


def progress_printer():
    """A progress(fraction, message) callback printing percent, elapsed time and ETA to stderr, at most once
    a second (and at the end)."""
    start = time.perf_counter()
    last = [-1.0]

    def progress(fraction: float, message: str) -> None:
        elapsed = time.perf_counter() - start
        if fraction < 1 and elapsed - last[0] < 1.0:
            return
        last[0] = elapsed
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else float("nan")
        print(f"{100 * fraction:5.1f}% {message} | {elapsed:.0f} s | ETA {eta:.0f} s", file=sys.stderr, flush=True)

    return progress


def cmd_model_build(args: argparse.Namespace) -> int:
    from engine.model.compiled import write_model_files

    for path in write_model_files():
        print(f"wrote {path}")
    return 0


def cmd_model_report(args: argparse.Namespace) -> int:
    from engine.analyses.model_report import model_report

    _print(model_report(), args.json)
    return 0


def cmd_model_moment_arms(args: argparse.Namespace) -> int:
    from engine.analyses.model_report import moment_arm_rows, read_poses

    rows = moment_arm_rows(read_poses(Path(args.poses)))
    if args.json:
        print(json.dumps(rows))
    else:
        import csv

        w = csv.DictWriter(sys.stdout, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from engine.learn.controller import load_controller
    from engine.provenance import BUILT_IN_CONTROLLERS
    from engine.trials.simulate import run_trial, write_trial

    controller = load_controller(args.controller)
    built_in = args.controller in BUILT_IN_CONTROLLERS
    if args.coordinator == "mcn" and built_in:
        raise UsageError(f"--coordinator mcn needs a trained --controller: {args.controller} has no MCN")
    if args.coordinator == "exact" and not built_in:
        controller = replace(controller, name=f"{controller.name}, exact coordination", exact_coordination=True)
    if args.kp is not None:
        controller = replace(controller, env_config=replace(controller.env_config, kp=args.kp))
    profile = load_profile(args.profile) if args.profile else None
    muscles = profile.patient_muscles() if profile is not None else None
    trial = run_trial(controller, np.radians(args.ankle_deg), np.radians(args.ankle_vel), args.seconds, muscles)
    paths = write_trial(trial, Path(args.out))
    summary = {"controller": trial.controller, "reason": trial.reason, "end_time_s": trial.end_time}
    if profile is not None:
        summary["profile"] = args.profile
    _print({**summary, **{k: str(v) for k, v in paths.items()}}, args.json)
    return 0


def cmd_bench_sim(args: argparse.Namespace) -> int:
    from engine.bench import bench_sim

    _print(bench_sim(args.envs, args.seconds, args.coordinator), args.json)
    return 0


def cmd_train(args: argparse.Namespace) -> int:

    import torch

    from engine.learn.train import train

    # The trainer's updates are small; one thread each keeps two trainers (or a trainer and its
    # rollout workers) from oversubscribing the cores.
    torch.set_num_threads(1)
    config = from_flags(TrainConfig, args)
    init_from = Path(args.init_from) if args.init_from else None
    env_config = from_flags(EnvConfig, args, only=TRAIN_TASK_FLAGS, reward=from_flags(RewardConfig, args))
    profile = load_profile(args.profile) if args.profile else None
    if profile is not None and config.patient_profiles:
        raise UsageError("--profile trains on one patient, --patient-profiles over many: give one of them")
    if config.init_std is not None and init_from is None:
        raise UsageError("--init-std restarts the exploration of a fine-tune: it needs --init-from")
    ppo = from_flags(PPOConfig, args, only=TRAIN_PPO_FLAGS)
    if config.init_std is not None and ppo.min_std is not None and config.init_std < ppo.min_std:
        raise UsageError(
            f"--init-std {config.init_std} is below the --min-std floor {ppo.min_std}: give at least the floor"
        )
    profiles = from_flags(ProfileDistribution, args)
    validation = labelled_paths(args.validation_profile, "--validation-profile", "PROFILE.json")
    if validation and not config.validate_every:
        raise UsageError("--validation-profile names what the validation runs: it needs --validate-every above 0")
    if not config.patient_profiles and profiles != ProfileDistribution():
        raise UsageError("the profile distribution's flags (--p-side, --side-min, ...) need --patient-profiles true")
    meta = train(
        Path(args.out),
        config,
        resume=args.resume,
        init_from=init_from,
        ppo=ppo,
        env_config=env_config,
        profile=profile,
        profiles=profiles if config.patient_profiles else None,
        validation_profiles=tuple(
            (label, load_profile(str(path), "--validation-profile")) for label, path in validation.items()
        ),
    )
    _print(
        {k: meta[k] for k in ("name", "method", "iterations", "transitions", "wall_time_s", "best_training_success")},
        args.json,
    )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from engine.provenance import BUILT_IN_CONTROLLERS
    from engine.trials.evaluate import evaluate

    if args.stochastic and args.controller in BUILT_IN_CONTROLLERS:
        raise UsageError(f"--stochastic: {args.controller} has no stochastic policy, only a learned controller has")
    report = progress_printer()
    profile = load_profile(args.profile) if args.profile else None
    result = evaluate(
        args.controller,
        args.trials,
        args.seed,
        workers=args.workers,
        muscles=profile.patient_muscles() if profile is not None else None,
        progress=lambda done, total: report(done / total, f"{done}/{total} trials"),
        stochastic=args.stochastic,
    )
    if profile is not None:
        result["profile"] = profile.model_dump()
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))
    _print(result, args.json)
    return 0


def cmd_region(args: argparse.Namespace) -> int:
    from engine.region.run import compute_region, write_region
    from engine.sim.profiles import MuscleProfile

    profile = load_profile(args.profile) if args.profile else MuscleProfile()
    result = compute_region(
        args.controller, args.trials, args.seed, profile, args.strategy, args.workers, progress=progress_printer()
    )
    paths = write_region(Path(args.out), result)
    _print({**result["json"]["figures"], **{k: str(v) for k, v in paths.items()}}, args.json)
    return 0


def load_profile(path: str, flag: str = "--profile"):
    """The MuscleProfile in a JSON file; a UsageError with one line per problem (naming `flag`) otherwise."""
    from pydantic import ValidationError

    from engine.sim.profiles import MuscleProfile

    try:
        text = Path(path).read_text()
    except OSError as e:
        raise UsageError(f"{flag} {path}: cannot read it ({e.strerror or e})") from None
    try:
        return MuscleProfile.model_validate_json(text)
    except ValidationError as e:
        lines = []
        for error in e.errors(include_url=False):
            where = ".".join(str(p) for p in error["loc"]) or "file"
            message = error["msg"].removeprefix("Value error, ")
            if error["type"] == "json_invalid":
                message = f"not valid JSON ({error.get('ctx', {}).get('error', message)})"
            elif isinstance(error.get("input"), int | float | str):
                message += f", got {error['input']!r}"
            lines.append(f"{flag} {path}: {where}: {message}")
        raise UsageError("\n".join(lines)) from None


def cmd_report(args: argparse.Namespace) -> int:
    from engine.analyses.paper_report import paper_report

    result = paper_report(args.controller, Path(args.out), labelled_paths(args.region), args.seed, args.successes)
    _print({"out": str(Path(args.out) / "report.json"), "leans": result["leans"]}, args.json)
    return 0


def cmd_rest_muscles(args: argparse.Namespace) -> int:
    from engine.analyses.rest_muscles import TARGET_POSE_DEG, rest_muscles

    given = (args.hip_deg, args.knee_deg, args.ankle_deg)
    pose = tuple(d if v is None else v for v, d in zip(given, TARGET_POSE_DEG, strict=True))
    result = rest_muscles(pose, tuple(args.controller or ()), args.seconds)
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))
    _print(result, args.json)
    return 0


def labelled_paths(items: list[str] | None, flag: str = "--region", path: str = "PATH/region.json") -> dict[str, Path]:
    """Repeated `flag` LABEL=PATH flags as {label: path}; underscores in a label read as spaces."""
    paths = {}
    for item in items or []:
        label, _, value = item.partition("=")
        if not value or not label:
            raise UsageError(f"{flag} expects LABEL={path}, got {item!r}")
        paths[label.replace("_", " ")] = Path(value)
    return paths


def cmd_conditions(args: argparse.Namespace) -> int:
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
    _print({"rows": result["rows"], **{k: str(v) for k, v in paths.items()}}, args.json)
    return 0


def cmd_outcomes(args: argparse.Namespace) -> int:
    from engine.analyses.outcomes import outcome_overlap
    from engine.model.constants import upright_omega
    from engine.region.run import read_trials_csv

    paths = labelled_paths(args.trials, "--trials", "DIR/trials.csv")
    for label, path in paths.items():
        if not path.is_file():
            raise UsageError(f"--trials {label}: {path} is not a file")
    try:
        result = outcome_overlap({label: read_trials_csv(path) for label, path in paths.items()}, upright_omega())
    except ValueError as e:
        raise UsageError(str(e)) from None
    _print(result, args.json)
    return 0


def cmd_dose_response(args: argparse.Namespace) -> int:
    from engine.analyses.dose_response import dose_response, write_dose_response

    result = dose_response(args.controller, args.trials, args.seed, args.workers, progress=_stderr)
    out = Path(args.out)
    write_dose_response(out, result)
    _print({"out": str(out), "shrink_onset": result["shrink_onset"]}, args.json)
    return 0


def cmd_page(args: argparse.Namespace) -> int:
    from engine.pages.draw import write_page

    try:
        page = write_page(Path(args.path), Path(args.out) if args.out else None)
    except ValueError as e:
        raise UsageError(str(e)) from None
    _print({"page": str(page)}, args.json)
    return 0


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def cmd_bench_region(args: argparse.Namespace) -> int:
    from engine.bench import bench_region, bench_region_executors

    if args.executor == "ray":
        cluster = ray_cluster(args, "--ray")  # None: local instances of 1 and 2 CPUs
        _print(bench_region_executors(args.controller, args.trials, args.seed, cluster), args.json)
    else:
        _print(bench_region(args.controller, args.trials, args.seed, args.adaptive_from), args.json)
    return 0


def cmd_bench_knee(args: argparse.Namespace) -> int:
    from engine.bench import bench_knee

    _print(bench_knee(), args.json)
    return 0


def cmd_bench_train(args: argparse.Namespace) -> int:
    from engine.bench import bench_train

    _print(bench_train(args.iterations, args.envs_per_worker), args.json)
    return 0


RAY_ADDRESS_ENV = "BALANCE_RAY_ADDRESS"


def ray_option(p: argparse.ArgumentParser, what: str, tasks: bool = True) -> None:
    """--ray ADDRESS, and for the commands that run trials --ray-workers N."""
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help=f"run the {what} on this Ray cluster: 'local', 'auto', HOST:PORT or ray://HOST:PORT "
        f"(default: {RAY_ADDRESS_ENV} if set, else local processes)",
    )
    if tasks:
        p.add_argument(
            "--ray-workers",
            type=int_range(1, 100_000, "--ray-workers"),
            help="with --ray: the Ray tasks a run of trials is cut into, in [1, 100000] (default: the cluster's CPUs)",
        )


def ray_cluster(args: argparse.Namespace, only_flag: str | None = None):
    """The RayCluster named by --ray, else by BALANCE_RAY_ADDRESS (unless only_flag), else None."""
    from engine.cluster import RayCluster

    address, source = getattr(args, "ray", None), "--ray"
    if address is None and only_flag is None:
        address, source = os.environ.get(RAY_ADDRESS_ENV) or None, RAY_ADDRESS_ENV
    if address is None:
        return None
    return RayCluster(address, getattr(args, "ray_workers", None), source)


@dataclass(frozen=True)
class CommandLine:
    """The parser and its two subcommand groups, so that the service can add its commands to them."""

    parser: argparse.ArgumentParser
    commands: Any  # argparse's subparsers action of `balance COMMAND`
    bench: Any  # ... and of `balance bench NAME`


def parser() -> argparse.ArgumentParser:
    return command_line().parser


class HelpFormatter(argparse.HelpFormatter):
    """Every flag's help ends with its default, or says that it is required or off unless given."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not action.option_strings or action.default is argparse.SUPPRESS or "%(default)" in text:
            return text
        if action.required:
            return f"{text} (required)"
        if action.nargs == 0:
            return f"{text} (default: off)"
        if action.default is None:
            return text if "default" in text else f"{text} (default: unset)"
        return f"{text} (default: %(default)s)"


JSON_HELP = "print the result as JSON instead of text"


class Parser(argparse.ArgumentParser):
    """argparse with HelpFormatter; subcommands' parsers are of this class too. A flag added without help
    (the service's commands add theirs to these parsers) is described by its name, so that its default shows."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        if kwargs.get("help") is None and args and str(args[0]).startswith("--"):
            kwargs["help"] = JSON_HELP if args[0] == "--json" else args[0][2:].replace("-", " ")
        return super().add_argument(*args, **kwargs)


def command_line() -> CommandLine:
    p = Parser(prog="balance", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    model = sub.add_parser("model", help="the MuJoCo model").add_subparsers(dest="model_command", required=True)
    model.add_parser("build", help="regenerate models/*.xml from the parameter tables").set_defaults(fn=cmd_model_build)
    rep = model.add_parser("report", help="mass, COM, contact points, knee choice, muscle forces against OpenSim")
    rep.add_argument("--json", action="store_true", help=JSON_HELP)
    rep.set_defaults(fn=cmd_model_report)
    ma = model.add_parser("moment-arms", help="MTU lengths and moment arms (OpenSim signs) on given poses")
    ma.add_argument("--poses", required=True, help="CSV with hip_flexion_r_deg, knee_angle_r_deg, ankle_angle_r_deg")
    ma.add_argument("--json", action="store_true", help=JSON_HELP)
    ma.set_defaults(fn=cmd_model_moment_arms)
    from engine.human.cli_strength import add_strength_parser

    add_strength_parser(model)

    sim = sub.add_parser("simulate", help="one trial of a controller, written as CSV and an OpenSim .mot")
    sim.add_argument(
        "--ankle-deg",
        type=float_range(-40, 40, "--ankle-deg"),
        required=True,
        help="initial ankle angle (deg), in [-40, 40]",
    )
    sim.add_argument(
        "--ankle-vel", type=float_range(-200, 200, "--ankle-vel"), default=0.0, help="initial ankle velocity (deg/s)"
    )
    sim.add_argument(
        "--seconds", type=float_range(0.05, 60, "--seconds"), default=10.0, help="trial length (s), in [0.05, 60]"
    )
    sim.add_argument(
        "--controller",
        default="baseline",
        help="trained/NAME, or 'baseline' (stable PD holding the target posture, Eq. 7 solved exactly)",
    )
    sim.add_argument(
        "--coordinator",
        choices=["mcn", "exact"],
        default=None,
        help="muscle coordination: the controller's own by default (its MCN; exact for the baseline)",
    )
    sim.add_argument(
        "--kp",
        type=float_range(0, 10000, "--kp"),
        default=None,
        help="PD stiffness (N m/rad); the controller's by default",
    )
    sim.add_argument(
        "--profile", help="JSON muscle profile of a subject (strength and time-constant scales); healthy by default"
    )
    sim.add_argument("--out", required=True, help="output directory (com.csv, joints.csv, joints.mot, activations.csv)")
    sim.add_argument("--json", action="store_true", help=JSON_HELP)
    sim.set_defaults(fn=cmd_simulate)

    tr = sub.add_parser("train", help="train a controller (CPN by PPO, MCN alongside) by one of the three methods")
    tr.add_argument("--out", required=True, help="directory, e.g. trained/method1")
    tr.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    add_flags(tr, TrainConfig, required=["method"])
    tr.add_argument(
        "--init-from",
        help="start from this controller's networks (method 3: method 2 from e.g. trained/method1; method 1 or 2: "
        "fine-tune it; with --patient-profiles true a healthy controller's, widened to observe the profile)",
    )
    tr.add_argument(
        "--profile",
        help="JSON muscle profile: train on this patient's muscles (a retrained condition); healthy by default",
    )
    tr.add_argument(
        "--validation-profile",
        action="append",
        help="LABEL=PROFILE.json (repeatable): a muscle profile the validation runs (--validate-every), the best "
        "mean success over them selects the networks; the training's own profile by default",
    )
    add_flags(tr, RewardConfig)
    add_flags(tr, EnvConfig, only=TRAIN_TASK_FLAGS)
    add_flags(tr, PPOConfig, only=TRAIN_PPO_FLAGS)
    add_flags(tr, ProfileDistribution)
    ray_option(tr, "rollout workers (as Ray actors, --workers of them)", tasks=False)
    tr.add_argument("--json", action="store_true", help=JSON_HELP)
    tr.set_defaults(fn=cmd_train)

    ev = sub.add_parser("evaluate", help="success and final posture on the method-2 test distribution")
    ev.add_argument("--controller", required=True, help="trained/NAME, 'baseline' or 'lqr' (the classical controller)")
    ev.add_argument("--trials", type=int_range(1, 10**6, "--trials"), default=1000, help="trials, in [1, 1000000]")
    ev.add_argument("--seed", type=int, default=0, help="seed of the initial states")
    ev.add_argument(
        "--profile", help="JSON muscle profile of a subject: the trials run on its muscles; healthy by default"
    )
    ev.add_argument("--workers", type=int_range(1, 64, "--workers"), default=2, help="simulation processes, in [1, 64]")
    ev.add_argument(
        "--stochastic",
        action="store_true",
        help="a learned controller samples its actions from the policy's Gaussian, as in training (seeded by "
        "--seed), instead of acting on its mean",
    )
    ray_option(ev, "trials")
    ev.add_argument("--out", help="also write the JSON here")
    ev.add_argument("--json", action="store_true", help=JSON_HELP)
    ev.set_defaults(fn=cmd_evaluate)

    rg = sub.add_parser("region", help="balance region (PBR and BR) of a controller for a subject profile")
    rg.add_argument("--controller", required=True, help="trained/NAME, 'baseline' or 'lqr' (the classical controller)")
    rg.add_argument(
        "--trials", type=int_range(10, 10**6, "--trials"), default=10000, help="dense trials, in [10, 1000000]"
    )
    rg.add_argument("--seed", type=int, default=0, help="seed of the initial states")
    rg.add_argument("--profile", help="JSON muscle profile (strength and time-constant scales)")
    rg.add_argument(
        "--strategy",
        choices=["dense", "adaptive"],
        default="dense",
        help="dense trials or the adaptive boundary search",
    )
    rg.add_argument("--workers", type=int_range(1, 64, "--workers"), default=2, help="simulation processes, in [1, 64]")
    ray_option(rg, "trials")
    rg.add_argument("--out", required=True, help="output directory (region.json, trials.csv)")
    rg.add_argument("--json", action="store_true", help=JSON_HELP)
    rg.set_defaults(fn=cmd_region)

    rp = sub.add_parser("report", help="the paper's analyses for a controller (report.json)")
    rp.add_argument("--controller", required=True, help="trained/NAME, 'baseline' or 'lqr' (the classical controller)")
    rp.add_argument("--out", required=True, help="output directory of report.json")
    rp.add_argument("--region", action="append", help="LABEL=DIR/region.json, e.g. method_1=regions/m1/region.json")
    rp.add_argument(
        "--successes",
        type=int_range(1, 10000, "--successes"),
        default=100,
        help="successful trials whose joint angles are drawn, in [1, 10000]",
    )
    rp.add_argument("--seed", type=int, default=0, help="random seed")
    ray_option(rp, "trials")
    rp.add_argument("--json", action="store_true", help=JSON_HELP)
    rp.set_defaults(fn=cmd_report)

    rm = sub.add_parser(
        "rest-muscles",
        help="the muscles Eq. 7 chooses to hold a standing pose still (static inverse dynamics, no PD), for each "
        "regularisation weighting; with --controller, beside that controller's own activations at rest",
    )
    rm.add_argument("--hip-deg", type=float_range(-30, 30, "--hip-deg"), help="static pose, both legs (default 0)")
    rm.add_argument("--knee-deg", type=float_range(-30, 10, "--knee-deg"), help="(default 0)")
    rm.add_argument("--ankle-deg", type=float_range(-20, 20, "--ankle-deg"), help="(default: the reference, 5.58)")
    rm.add_argument(
        "--controller",
        action="append",
        help="trained/NAME (repeatable): one trial from the reference ankle angle at rest, exact coordination",
    )
    rm.add_argument("--seconds", type=float_range(3, 60, "--seconds"), default=10.0, help="length of that trial")
    rm.add_argument("--out", help="also write the JSON here")
    rm.add_argument("--json", action="store_true", help=JSON_HELP)
    rm.set_defaults(fn=cmd_rest_muscles)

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

    pg = sub.add_parser("page", help="draw the HTML page of a data file (region, curve, condition, report, ...)")
    pg.add_argument(
        "path", help="region.json, curve.csv, condition.json, dose_response.json, report.json, com.csv or their dir"
    )
    pg.add_argument("--out", help="the page's path (default: beside the data, e.g. region.html)")
    pg.add_argument("--json", action="store_true", help=JSON_HELP)
    pg.set_defaults(fn=cmd_page)

    from engine.protocols.cli import add_protocol_parser

    add_protocol_parser(sub)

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
    return CommandLine(p, sub, bench)


class UsageError(Exception):
    """Arguments that parse one by one but do not go together."""


def run_command(cli: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse argv and run its command; a named input that is not there is a usage error, not a traceback."""
    from engine.cluster import ClusterError, use_cluster

    args = cli.parse_args(argv)
    try:
        cluster = None if args.fn is cmd_bench_region else ray_cluster(args) if hasattr(args, "ray") else None
        with use_cluster(cluster):
            return args.fn(args)
    except (UsageError, FileNotFoundError, ClusterError) as e:  # FileNotFoundError: a controller, profile or poses
        cli.exit(2, f"balance: error: {e}\n")


def main(argv: list[str] | None = None) -> int:
    return run_command(parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
