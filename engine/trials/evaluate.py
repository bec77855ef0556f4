"""`balance evaluate`: a controller's success on the method-2 test distribution, reported as the paper does,
with the muscle activations it comes to rest with, against targets from quiet human standing."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from engine.model.compiled import MUSCLE_NAMES, SIDED_MUSCLE_NAMES, SIDES, named
from engine.provenance import controller_hash, model_hash
from engine.sim.balance_env import TERMINATION_REASONS
from engine.sim.config import model_record
from engine.sim.human.body import Body
from engine.sim.human.subject import subject_muscles
from engine.sim.muscles import MuscleParameters
from engine.sim.profiles import MuscleProfile
from engine.sim.rsi import REFERENCE_ANKLE_RAD, InitialStateDistribution, method_distribution
from engine.trials.episodes import SETTLE_SPEED, SWAY_WINDOW_S, TrialBatch
from engine.trials.runner import TrialRunner

REST_TARGETS = {"sum_max": 1.0, "tib_ant_max": 0.05, "side_difference_max": 0.02}
"""Targets for the mean activations at rest (per muscle, 0-1): in quiet standing a person holds the ankle
mainly with low steady soleus activity, gastrocnemius intermittent, tibialis anterior mostly silent (dos Anjos
et al. 2017). Summed over the 18 muscles at most sum_max; soleus the largest plantarflexor activation on each
side; tibialis anterior at most tib_ant_max; each muscle's right and left within side_difference_max."""
PLANTARFLEXORS = ("gastroc", "soleus")
"""The model's plantarflexors (tibialis anterior is its only dorsiflexor)."""


def method2_test_distribution() -> InitialStateDistribution:
    """The method-2 test distribution: ankle N(REFERENCE_ANKLE_RAD, 0.1) rad, velocity N(-omega theta, 0.1)
    rad/s."""
    return method_distribution(2)


def sample_initial_states(n: int, seed: int, distribution: InitialStateDistribution | None = None) -> np.ndarray:
    """(n, 2) initial ankle angle and velocity, reproducible from the seed."""
    angle, velocity = (distribution or method2_test_distribution()).sample(np.random.default_rng(seed), n)
    return np.column_stack([angle, velocity])


def summarise(trials: TrialBatch) -> dict:
    """Success rate, counts by termination reason, Table-2 final posture (successes), time to settle."""
    ok = trials.success
    counts = {name: int(np.sum(trials.reason == code)) for code, name in enumerate(TERMINATION_REASONS) if code}
    joints = np.degrees(trials.final_joints[ok])
    # Table 2 reports one leg; the model is symmetric in the sagittal plane, so right and left are pooled.
    columns = {
        "pelvis_tilt_deg": joints[:, 0],
        "hip_deg": np.concatenate([joints[:, 1], joints[:, 4]]),
        "knee_deg": np.concatenate([joints[:, 2], joints[:, 5]]),
        "ankle_deg": np.concatenate([joints[:, 3], joints[:, 6]]),
        "com_x_m": trials.final_com[ok, 0],
    }
    posture = {k: {"mean": _stat(np.mean, v), "sd": _stat(np.std, v)} for k, v in columns.items()}
    settle = trials.settle_time[ok]
    sway = trials.final_sway[ok]
    settled = settle[np.isfinite(settle)]
    return {
        "trials": len(ok),
        "successes": int(ok.sum()),
        "success_rate": float(ok.mean()) if len(ok) else float("nan"),
        "terminations": counts,
        "final_posture": posture,
        "settle_time_s": {
            "mean": _stat(np.mean, settled),
            "sd": _stat(np.std, settled),
            "settled_fraction_of_successes": float(len(settled) / max(len(settle), 1)),
            "threshold_m_per_s": SETTLE_SPEED,
        },
        "residual_sway_m_per_s": {
            "median": _stat(np.median, sway),
            "p10": _stat(lambda v: np.percentile(v, 10), sway),
            "p90": _stat(lambda v: np.percentile(v, 90), sway),
            "measure": f"half the range of COM x velocity over a success's last {SWAY_WINDOW_S:g} s",
        },
        "rest_activation": rest_activation(trials.final_activation[ok]),
    }


def rest_activation(final_activation: np.ndarray) -> dict:
    """Muscle activations at rest from the successes' final_activation (K, 18): per muscle the median over
    successes (and 10th and 90th percentiles), the median of the per-trial sums, and the REST_TARGETS check
    of the medians."""
    k = len(final_activation)

    def per_muscle(q: float) -> dict[str, float] | None:
        return named(SIDED_MUSCLE_NAMES, np.percentile(final_activation, q, axis=0)) if k else None

    return {
        "measure": f"mean activation over every physics step of a success's last {SWAY_WINDOW_S:g} s, "
        "median (p10, p90) over successes",
        "successes": k,
        "median": per_muscle(50),
        "p10": per_muscle(10),
        "p90": per_muscle(90),
        "sum_median": _stat(np.median, final_activation.sum(axis=1)),
        "targets": rest_targets(np.median(final_activation, axis=0)) if k else None,
    }


def rest_targets(activation: np.ndarray) -> dict:
    """REST_TARGETS checked on mean activations at rest (18,), right then left: each check's value, its
    target and whether it is met, and whether all are."""
    a = dict(zip(SIDED_MUSCLE_NAMES, np.asarray(activation, dtype=float).tolist(), strict=True))
    total = sum(a.values())
    lead = {s: a[f"soleus_{s}"] - max(a[f"{m}_{s}"] for m in PLANTARFLEXORS if m != "soleus") for s in SIDES}
    tib_ant = max(a[f"tib_ant_{s}"] for s in SIDES)
    sides = max(abs(a[f"{m}_r"] - a[f"{m}_l"]) for m in MUSCLE_NAMES)
    checks = {
        "sum": (round(total, 4), f"<= {REST_TARGETS['sum_max']}", total <= REST_TARGETS["sum_max"]),
        "soleus_lead_over_other_plantarflexors": (
            {s: round(v, 4) for s, v in lead.items()},
            "> 0 on each side",
            all(v > 0 for v in lead.values()),
        ),
        "tib_ant_max": (round(tib_ant, 4), f"<= {REST_TARGETS['tib_ant_max']}", tib_ant <= REST_TARGETS["tib_ant_max"]),
        "largest_side_difference": (
            round(sides, 4),
            f"<= {REST_TARGETS['side_difference_max']}",
            sides <= REST_TARGETS["side_difference_max"],
        ),
    }
    result: dict = {name: {"value": v, "target": t, "met": bool(ok)} for name, (v, t, ok) in checks.items()}
    result["all_met"] = all(c["met"] for c in result.values())
    return result


def _stat(fn, values: np.ndarray) -> float | None:
    return float(fn(values)) if len(values) else None


def evaluate(
    spec: str,
    trials: int,
    seed: int,
    workers: int = 2,
    muscles: MuscleParameters | None = None,
    progress: Callable[[int, int], None] | None = None,
    stochastic: bool = False,
    profile: MuscleProfile | None = None,
    body: Body | None = None,
) -> dict:
    """Evaluate the controller `spec` (a directory or 'baseline') on `trials` method-2 test states;
    progress(done, total) is called as trials end. stochastic: the learned policy samples its actions, as
    in training (the shipped figures are of its mean, the deterministic policy).

    profile: the subject's, in the model the controller drives (engine.sim.human.subject.subject_muscles;
    its latency_ms overrides the controller's), used when `muscles` is None; body: the subject's body (None:
    the controller's own)."""
    initial = sample_initial_states(trials, seed)
    latency_ms = profile.latency_ms if profile is not None else None
    runner = TrialRunner(str(spec), workers, muscles=muscles, latency_ms=latency_ms, body=body)
    if muscles is None and profile is not None:
        runner.muscles = subject_muscles(runner.controller.env_config, profile)
    with runner:
        batch = runner.run(initial, seed=seed, progress=progress, stochastic=stochastic)
    return {
        "controller": str(spec),
        "controller_sha256": controller_hash(spec),
        "model_sha256": model_hash(runner.controller.env_config.pelvis_joint),
        **model_record(runner.controller.env_config),
        "seed": seed,
        "policy": "stochastic" if stochastic else "deterministic",
        "distribution": f"method-2 test: ankle N({REFERENCE_ANKLE_RAD}, 0.1) rad, velocity N(-omega * angle, 0.1)"
        " rad/s",
        **summarise(batch),
    }
