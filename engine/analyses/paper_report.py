"""`balance report`: the paper's analyses (section 3) reproduced for one controller, as one HTML page.

- Table 2: final posture of 100 random successful trials from the method-2 test distribution, beside the
  paper's three methods and its experimental column.
- Forward lean (8 deg, SD 0.1 deg) and backward lean (-1.45 deg, SD 0.1 deg), zero velocity: 100
  successful trials each; COM trajectories and mean +- SD histories of COM state, joint angles and the
  18 activations (Figures 7-10), with the time to settle, and beside them the activations each comes to
  rest with (mean over a success's last 2 s, median over successes) against the quiet-standing targets.
- Dense regions of methods 1-3 (region.json files) beside the paper's success rates and PBR counts.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from engine.model.compiled import MUSCLE_NAMES, SIDES
from engine.sim.rsi import InitialStateDistribution
from engine.trials.episodes import TrialBatch, settle_time
from engine.trials.evaluate import (
    method2_test_distribution,
    rest_activation,
    sample_initial_states,
    summarise,
)
from engine.trials.runner import TrialRunner

PAPER_TABLE_2 = {  # mean, SD; degrees and metres
    "pelvis_tilt_deg": {
        "method 1": (-3.388, 3.879),
        "method 2": (-8.663, 2.782),
        "method 3": (-9.162, 2.668),
        "experimental": (-2.885, 3.059),
    },
    "hip_deg": {
        "method 1": (-0.606, 1.136),
        "method 2": (3.265, 1.493),
        "method 3": (1.896, 0.688),
        "experimental": (-6.750, 3.543),
    },
    "knee_deg": {
        "method 1": (-1.436, 4.093),
        "method 2": (-4.560, 1.070),
        "method 3": (-0.261, 1.726),
        "experimental": (0.763, 4.327),
    },
    "ankle_deg": {
        "method 1": (5.971, 1.541),
        "method 2": (10.421, 1.404),
        "method 3": (8.103, 0.500),
        "experimental": (5.289, 2.110),
    },
    "com_x_m": {
        "method 1": (0.049, 0.023),
        "method 2": (0.108, 0.033),
        "method 3": (0.104, 0.023),
        "experimental": (0.0302, 0.0155),
    },
}
PAPER_REGIONS = {  # overall success rate, successes inside the PBR, internal success rate
    "method 1": {"success_rate": 0.5959, "pbr_successes": 5959, "internal_success_rate": 0.9877},
    "method 2": {"success_rate": 0.1631, "pbr_successes": 1631, "internal_success_rate": 0.4272},
    "method 3": {"success_rate": 0.4160, "pbr_successes": 4160, "internal_success_rate": 0.8738},
}
LEANS = {"forward": 8.0, "backward": -1.45}  # mean initial ankle angle (deg), SD 0.1 deg, zero velocity
JOINTS = ("pelvis_tilt", "hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l")
ACTIVATIONS = tuple(f"{m}_{s}" for s in SIDES for m in MUSCLE_NAMES)


def successful_trials(
    runner: TrialRunner,
    distribution: InitialStateDistribution,
    wanted: int,
    seed: int,
    full_history: bool,
    max_rounds: int = 5,
) -> tuple[TrialBatch, int, int]:
    """Run trials from the distribution until `wanted` succeed; returns the first `wanted` successes, the
    trials run and the successes among them."""
    parts, successes, run = [], 0, 0
    for round_ in range(max_rounds):
        n = max(16, int((wanted - successes) / max(successes / run, 0.2) * 1.2)) if run else int(wanted * 1.3)
        batch = runner.run(
            sample_initial_states(n, seed + 7919 * round_, distribution),
            keep_trajectories=True,
            seed=seed + round_,
            full_history=full_history,
        )
        parts.append(batch)
        successes += int(batch.success.sum())
        run += n
        if successes >= wanted:
            break
    batch = TrialBatch.concatenate(parts)
    ok = np.flatnonzero(batch.success)[:wanted]
    return batch.select(ok), run, successes


def paper_report(
    controller: str,
    out: Path,
    region_files: dict[str, Path] | None = None,
    seed: int = 0,
    successes: int = 100,
    workers: int = 2,
) -> dict:
    """Run the analyses and write report.json into out (`balance page` draws its page)."""
    out.mkdir(parents=True, exist_ok=True)
    result: dict = {"controller": controller, "seed": seed}
    with TrialRunner(controller, workers) as runner:
        posture, run, _ = successful_trials(runner, method2_test_distribution(), successes, seed, full_history=False)
        summary = summarise(posture)
        result["table_2"] = {"trials_run": run, **summary["final_posture"]}
        result["rest_activation"] = summary["rest_activation"]
        result["leans"] = {}
        result["lean_series"] = {}
        for name, deg in LEANS.items():
            dist = InitialStateDistribution(np.radians(deg), np.radians(0.1), 0.0, 0.0)
            trials, run, recovered = successful_trials(runner, dist, successes, seed + 1, full_history=True)
            settle = np.array([settle_time(t[:, 0], t[:, 2]) for t in trials.trajectories or []])
            result["leans"][name] = {
                "mean_ankle_deg": deg,
                "trials_run": run,
                "successes": recovered,
                "success_rate": recovered / run,
                "trials_shown": len(trials.reason),
                "settle_time_s": {
                    "mean": float(np.nanmean(settle)) if np.isfinite(settle).any() else None,
                    "settled": int(np.isfinite(settle).sum()),
                },
                "rest_activation": rest_activation(trials.final_activation),
            }
            result["lean_series"][name] = lean_series(trials)
    result["regions"] = {}
    for label, path in (region_files or {}).items():
        data = json.loads(Path(path).read_text())["figures"]
        result["regions"][label] = {
            k: data.get(k)
            for k in (
                "trials",
                "success_rate",
                "successes",
                "internal_success_rate",
                "trials_inside_pbr",
                "pbr_area",
                "br_area",
            )
        }
    (out / "report.json").write_text(json.dumps(result, indent=2))
    return result


def lean_series(trials: TrialBatch, digits: int = 5) -> dict:
    """What the report page draws of a lean's successes, rounded to `digits` significant digits: the common
    time grid (T,), mean and SD of the full histories (T, 27: COM x and v, 7 joint angles, 18 activations),
    the initial and final COM states (K, 2) and each muscle's median resting activation (18,)."""
    assert trials.trajectories is not None
    T = min(len(t) for t in trials.trajectories)
    stack = np.stack([t[:T] for t in trials.trajectories])

    def rounded(a: np.ndarray) -> list:
        return np.vectorize(lambda v: float(f"{v:.{digits}g}"))(a).tolist() if a.size else a.tolist()

    rest = np.median(trials.final_activation, axis=0) if len(trials.final_activation) else np.zeros(len(ACTIVATIONS))
    return {
        "time_s": rounded(stack[0, :, 0]),
        "mean": rounded(stack[:, :, 1:].mean(axis=0)),
        "sd": rounded(stack[:, :, 1:].std(axis=0)),
        "initial_com": rounded(trials.initial_com),
        "final_com": rounded(trials.final_com),
        "rest_median": rounded(rest),
    }
