"""Validation selects a training's networks: held-out trials through processes kept warm between calls."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_training import TINY_PPO, tiny_config

from engine.cli import UsageError, labelled_paths
from engine.learn.train import CANDIDATE_DIR, TrainConfig, Trainer
from engine.learn.validation import ValidationSet, Validator
from engine.region.run import REST_EXIT_S
from engine.sim.profiles import MuscleProfile
from engine.trials.runner import run_trials_parallel

ROOT = Path(__file__).parents[1]
PARALYSED = MuscleProfile.model_validate_json((ROOT / "trained/conditions/left_paralysed/profile.json").read_text())


def direct_success(controller: Path, validation: ValidationSet, profile: MuscleProfile) -> float:
    batch = run_trials_parallel(
        str(controller),
        validation.initial_states(),
        workers=1,
        muscles=profile.patient_muscles(),
        seed=validation.seed,
        rest_exit_s=REST_EXIT_S,
    )
    return float(np.mean(batch.success))


def test_validator_matches_direct_trials_and_reloads_a_rewritten_controller(tmp_path):
    validation = ValidationSet(4, 1, (("healthy", MuscleProfile()), ("left paralysed", PARALYSED)))
    candidate = tmp_path / "candidate"
    candidate.mkdir()
    validator = Validator(validation, workers=2)
    try:
        results = {}
        for name in ("method1", "adaptive"):  # the same path, rewritten: the warm workers must load it again
            shutil.copy(ROOT / "trained" / name / "controller.pt", candidate / "controller.pt")
            results[name] = validator.success(candidate)
    finally:
        validator.close()
    for label, profile in validation.profiles:  # the rewritten one: the workers loaded it anew
        assert results["adaptive"][label] == direct_success(ROOT / "trained/adaptive", validation, profile), label
    for result in results.values():
        assert result["mean"] == pytest.approx((result["healthy"] + result["left paralysed"]) / 2)
        assert result["worst"] == min(result["healthy"], result["left paralysed"])
    # method 1 recovers 1.8% of the test states with a paralysed left side, trained/adaptive 63.9%
    assert results["method1"]["left paralysed"] < results["method1"]["healthy"]
    assert results["adaptive"]["left paralysed"] > 0  # the conditioned controller stands on one leg


@pytest.fixture(scope="module")
def validated_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("validated")
    config = tiny_config(workers=1, validate_every=1, validation_trials=3, validation_seed=3, validation_score="worst")
    profiles = (("healthy", MuscleProfile()), ("left paralysed", PARALYSED))
    trainer = Trainer(out, config, TINY_PPO, log=lambda *_: None, validation_profiles=profiles)
    trainer.run()
    return out, trainer


def test_training_validates_every_iteration_and_keeps_the_best(validated_run):
    out, trainer = validated_run
    rows = trainer.state.curve
    assert all({"validation_healthy", "validation_left paralysed", "validation_worst"} <= set(r) for r in rows)
    scores = [r["validation_worst"] for r in rows]
    best = int(np.argmax(scores))  # the first of equal ones: a later one is kept only if strictly better
    assert trainer.state.best_validation == scores[best]
    assert trainer.state.best_validation_iteration == rows[best]["iteration"]
    assert (out / "best" / "controller.pt").exists() and (out / CANDIDATE_DIR / "controller.pt").exists()
    meta = trainer.write_metadata()
    assert meta["validation"] == {
        "every": 1,
        "trials": 3,
        "seed": 3,
        "profiles": ["healthy", "left paralysed"],
        "score": "worst",
        "best_score": scores[best],
        "best_iteration": rows[best]["iteration"],
    }


def test_resume_keeps_the_validation_profiles(validated_run):
    out, trainer = validated_run
    resumed = Trainer.resume(out, iterations=3, log=lambda *_: None)
    assert resumed.validation == trainer.validation
    assert resumed.state.best_validation == trainer.state.best_validation


def test_a_validation_profile_needs_its_label():
    with pytest.raises(UsageError, match=re.escape("--validation-profile expects LABEL=PROFILE.json, got 'no-label'")):
        labelled_paths(["no-label"], "--validation-profile", "PROFILE.json")


def test_validation_profiles_need_validation():
    with pytest.raises(ValueError, match="validate_every"):
        Trainer(Path("unused"), TrainConfig(), validation_profiles=(("healthy", MuscleProfile()),))


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--validation-profile", "x=trained/conditions/weak30/profile.json"], "needs --validate-every above 0"),
        (["--validate-every", "5", "--validation-seed", "0"], "--validation-seed"),
        (["--validate-every", "5", "--validation-profile", "x=missing.json"], "--validation-profile missing.json"),
    ],
)
def test_train_cli_rejects_bad_validation_flags(tmp_path, flags, message):
    run = subprocess.run(
        [sys.executable, "-m", "engine.cli", "train", "--method", "1", "--out", str(tmp_path / "run"), *flags],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode != 0
    assert message in run.stderr
    assert not (tmp_path / "run").exists()
