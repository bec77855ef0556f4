"""`balance train`: PPO for the CPN with the MCN learned alongside, on spawned rollout workers (Ray actors
inside `engine.cluster.use_cluster`).

One iteration: every worker runs `steps` control steps on its environments with the current networks;
the trainer computes GAE, runs the PPO epochs, updates the observation normaliser, adds the logged Eq. 7
tuples to the MCN's buffer and takes MCN steps. Before the first iteration the MCN is pre-trained on
tuples logged while the exact solver drives the muscles, so the policy never starts on a random muscle
layer. Everything needed to resume (networks, optimisers, normaliser, buffer, RNG, curve) is checkpointed.
"""

from __future__ import annotations

import copy
import csv
import json
import shutil
import signal
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from engine.control.controller import dataclass_from_dict, env_config_from_dict, load_mcn, save_controller
from engine.control.policy import ActorCritic, PPOConfig, RunningNorm
from engine.learn.config import TrainConfig
from engine.learn.mcn_training import CoordinationBuffer, tracking_error, train_mcn
from engine.learn.ppo import gae_advantages, learning_rate_at, ppo_update
from engine.learn.sampler import SUCCESS, RolloutRequest, Sampler, rollout_worker_args, start_sampler
from engine.learn.validation import ValidationSet, Validator
from engine.learn.widen import layout_columns, widen_actor_critic, widen_norm_columns
from engine.model.constants import physics_hz
from engine.provenance import CONTROLLER_FILE, git_commit
from engine.sim.balance_env import TERMINATION_REASONS, EnvConfig, action_dim, observation_dim
from engine.sim.config import model_record, observation_layout
from engine.sim.coordination import MCNConfig, MuscleCoordinationNet
from engine.sim.profiles import MuscleProfile, ProfileDistribution, profile_features

CHECKPOINT_FILE = "checkpoint.pt"
CURVE_FILE = "curve.csv"
STOP_FILE = "STOP"
CANDIDATE_DIR = "candidate"  # the networks under validation
CHECKPOINT_TUPLES = 20_000  # MCN tuples kept in a checkpoint (the buffer refills within a few iterations)


@dataclass
class TrainState:
    iteration: int = 0
    transitions: int = 0
    wall_s: float = 0.0
    phase: int = 1
    best_success: float = -1.0
    best_validation: float = -1.0  # validation score of the kept networks (with validate_every)
    best_validation_iteration: int = 0
    curve: list[dict] = field(default_factory=list)
    commits: list[str] = field(default_factory=list)  # code version of each run (the first, then resumes)


class Trainer:
    def __init__(
        self,
        out: Path,
        config: TrainConfig,
        ppo: PPOConfig | None = None,
        env_config: EnvConfig | None = None,
        init_from: Path | None = None,
        log=print,
        profile: MuscleProfile | None = None,
        profiles: ProfileDistribution | None = None,
        validation_profiles: tuple[tuple[str, MuscleProfile], ...] = (),
    ):
        """profile: one patient's muscles to train on (a condition of the paper's section 3); healthy by
        default. Not with config.patient_profiles, which draws a patient for every episode from `profiles`
        (ProfileDistribution() by default). validation_profiles: (label, profile) pairs that the validation
        (config.validate_every) runs; by default the training's own profile (healthy with patient_profiles)."""
        if profile is not None and config.patient_profiles:
            raise ValueError("a fixed profile and patient_profiles exclude each other")
        if profiles is not None and not config.patient_profiles:
            raise ValueError("a profile distribution is drawn from only with patient_profiles")
        self.profiles = (profiles or ProfileDistribution()) if config.patient_profiles else None
        self.out, self.config, self.log = out, config, log
        self.profile = None if profile is None or profile.is_healthy() else profile
        if validation_profiles and not config.validate_every:
            raise ValueError("validation profiles are run only with validate_every")
        self.validation = ValidationSet(
            config.validation_trials,
            config.validation_seed,
            validation_profiles or (("training profile" if self.profile else "healthy", profile or MuscleProfile()),),
        )
        self.validator: Validator | None = None
        self.ppo = ppo or PPOConfig()
        self.base_env_config = env_config or EnvConfig()
        if config.patient_profiles:  # one side may be weaker: each side gets its own targets
            self.base_env_config = replace(self.base_env_config, profile_observation=True, symmetric_action=False)
        self.init_from = init_from
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.obs_dim = observation_dim(self.base_env_config)
        self.model = ActorCritic(self.obs_dim, action_dim(self.base_env_config), self.ppo.hidden, self.ppo.initial_std)
        self.optimiser = torch.optim.Adam(self.model.parameters(), lr=self.ppo.learning_rate)
        self.average: ActorCritic | None = None  # with config.policy_average: the averaged networks
        self.norm = RunningNorm(self.obs_dim)
        self.mcn = MuscleCoordinationNet(MCNConfig())
        self.mcn_optimiser = torch.optim.Adam(self.mcn.parameters(), lr=config.mcn_learning_rate)
        self.buffer = CoordinationBuffer(config.mcn_buffer)
        self.state = TrainState()
        self.mcn_report: dict = {}
        self.pool: Sampler | None = None
        self._stop = False

    # ------------------------------------------------------------------------------ set-up and state
    def env_config(self) -> EnvConfig:
        return replace(self.base_env_config, initial_state=self.config.distribution(self.state.phase))

    def steps_per_iteration(self) -> int:
        n = self.config.workers * self.config.envs_per_worker
        return max(1, int(np.ceil(self.ppo.transitions_per_iteration / n)))

    def _start_pool(self) -> None:
        if self.pool is not None:
            self.pool.close()
        seed = self.config.seed + 7919 * (self.state.iteration + 1)
        c = self.config
        args = rollout_worker_args(
            c.workers,
            self.env_config(),
            self.ppo,
            c.envs_per_worker,
            seed,
            muscles=self.profile.muscles() if self.profile else None,
            profiles=self.profiles,
        )
        self.pool = start_sampler(args)

    def save_checkpoint(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        payload = {
            "config": asdict(self.config),
            "ppo": asdict(self.ppo),
            "env_config": asdict(self.base_env_config),
            "model": self.model.state_dict(),
            "average": self.average.state_dict() if self.average is not None else None,
            "optimiser": self.optimiser.state_dict(),
            "mcn": self.mcn.state_dict(),
            "mcn_config": self.mcn.config.to_dict(),
            "mcn_optimiser": self.mcn_optimiser.state_dict(),
            "norm": self.norm.state_dict(),
            "state": asdict(self.state),
            "mcn_report": self.mcn_report,
            "rng": self.rng.bit_generator.state,
            "buffer": self.buffer.latest(CHECKPOINT_TUPLES),
            "profile": self.profile.model_dump() if self.profile else None,
            "profile_distribution": asdict(self.profiles) if self.profiles else None,
            "validation_profiles": [(label, p.model_dump()) for label, p in self.validation.profiles],
        }
        tmp = self.out / (CHECKPOINT_FILE + ".tmp")
        torch.save(payload, tmp)
        tmp.replace(self.out / CHECKPOINT_FILE)
        self._write_curve()

    @classmethod
    def resume(cls, out: Path, iterations: int | None = None, log=print) -> Trainer:
        saved = torch.load(out / CHECKPOINT_FILE, weights_only=False)
        config = dataclass_from_dict(TrainConfig, saved["config"])
        if iterations is not None:
            config = replace(config, iterations=iterations)
        trainer = cls(
            out,
            config,
            dataclass_from_dict(PPOConfig, saved["ppo"]),
            env_config_from_dict(saved["env_config"]),
            log=log,
            profile=MuscleProfile(**saved["profile"]) if saved.get("profile") else None,
            profiles=dataclass_from_dict(ProfileDistribution, d) if (d := saved.get("profile_distribution")) else None,
            validation_profiles=tuple((label, MuscleProfile(**p)) for label, p in saved.get("validation_profiles", []))
            if config.validate_every
            else (),
        )
        trainer.model.load_state_dict(saved["model"])
        if saved.get("average") is not None:
            trainer.average = copy.deepcopy(trainer.model)
            trainer.average.load_state_dict(saved["average"])
        trainer.optimiser.load_state_dict(saved["optimiser"])
        trainer.mcn = load_mcn(saved)  # the checkpoint's own architecture (1 for a checkpoint without one)
        trainer.mcn_optimiser = torch.optim.Adam(trainer.mcn.parameters(), lr=config.mcn_learning_rate)
        trainer.mcn_optimiser.load_state_dict(saved["mcn_optimiser"])
        trainer.norm = RunningNorm.from_state_dict(saved["norm"])
        trainer.state = TrainState(**saved["state"])
        trainer.mcn_report = saved["mcn_report"]
        trainer.rng.bit_generator.state = saved["rng"]
        buf = saved["buffer"]
        trainer.buffer.add(buf["A"], buf["b"], buf["tau"])
        return trainer

    def load_networks(self, directory: Path) -> None:
        """Start from the networks of a saved controller (method 3 from method 1's best). The MCN keeps its
        own architecture (its forward function) and trains with the current leak, so that an output that
        died in an architecture-1 network can come back."""
        saved = torch.load(directory / "controller.pt", weights_only=True)
        policy, norm = saved["policy"], saved["norm"]
        if saved["obs_dim"] != self.obs_dim or saved["act_dim"] != self.model.log_std.shape[0]:
            policy, norm = self._widened(saved)
        self.model.load_state_dict(policy)
        self.norm = RunningNorm.from_state_dict(norm)
        own = MCNConfig.from_dict(saved.get("mcn_config"))
        self.mcn = load_mcn(saved, replace(own, leak=MCNConfig().leak))
        self.optimiser = torch.optim.Adam(self.model.parameters(), lr=self.ppo.learning_rate)
        self.mcn_optimiser = torch.optim.Adam(self.mcn.parameters(), lr=self.config.mcn_learning_rate)

    def _widened(self, saved: dict) -> tuple[dict, dict]:
        """A saved controller's networks widened to this task's observation and action (engine.learn.widen):
        each observation block it has keeps its weights, new blocks start at zero weight, so the widened
        policy acts as the saved one did. New blocks are normalised by the training distribution's own
        statistics (profile, latency), a stacked past body state by the newest one's."""
        old = observation_layout(env_config_from_dict(saved["env_config"]))
        new = observation_layout(self.env_config())
        weights, statistics = layout_columns(old, new)
        mean, var = np.zeros(self.obs_dim), np.ones(self.obs_dim)
        names = [name for name, size in new for _ in range(size)]
        needs = {name for name, column in zip(names, statistics, strict=True) if column < 0}
        if needs & {"profile", "latency"}:
            if self.profiles is None:
                raise ValueError(
                    f"--init-from: its networks observe {saved['obs_dim']} values, this task's {self.obs_dim} "
                    "include the patient's profile: only a training over patient profiles can widen to it"
                )
            rng = np.random.default_rng(self.config.seed)
            features = {"profile": profile_features(*self.profiles.sample(rng, 20_000))}
            features["latency"] = self.profiles.sample_latency(rng, 20_000)[:, None] / 1000.0
            for name in needs & set(features):
                columns = [k for k, n in enumerate(names) if n == name]
                mean[columns], var[columns] = features[name].mean(axis=0), features[name].var(axis=0) + 1e-6
        policy = widen_actor_critic(
            saved["policy"], len(self.ppo.hidden), self.obs_dim, self.model.log_std.shape[0], weights
        )
        norm = widen_norm_columns(saved["norm"], statistics, mean, var)
        self.log(
            f"widened {saved['obs_dim']} -> {self.obs_dim} observations, {saved['act_dim']} -> "
            f"{self.model.log_std.shape[0]} targets: the same targets as the controller it starts from"
        )
        return policy, norm

    # ------------------------------------------------------------------------------ the loop
    def request_stop(self, *_) -> None:
        self._stop = True
        self.log("stop requested: finishing this iteration and checkpointing")

    def start_networks(self) -> None:
        """Set up a run's first iteration: load init_from's networks (and restart their SD at init_std), pick
        the phase, raise the SD to min_std so that the first rollouts already explore at the floor, and start
        the policy average from these networks."""
        if self.init_from is not None:
            self.load_networks(self.init_from)
            if self.config.init_std is not None:
                with torch.no_grad():
                    self.model.log_std.fill_(float(np.log(self.config.init_std)))
            self.state.phase = 2
            self.mcn_report["init_from"] = str(self.init_from)
        elif self.config.method == 2:
            self.state.phase = 2
        self.model.hold_std_floor(self.ppo.min_std)
        self._restart_average()

    def run(self) -> TrainState:
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)
        (self.out / STOP_FILE).unlink(missing_ok=True)  # a stop file left by the previous run
        self.state.commits.append(git_commit())
        fresh = self.state.iteration == 0
        if fresh:
            self.start_networks()
        self._start_pool()
        if self.config.validate_every:
            self.validator = Validator(self.validation, self.config.workers)
        try:
            if fresh and self.init_from is None:
                self.pretrain_mcn()
            while self.state.iteration < self.config.iterations and not self._stop:
                if (self.out / STOP_FILE).exists():
                    self.log(f"{STOP_FILE} file found: stopping")
                    break
                self.iterate()
                if self.state.iteration % self.config.checkpoint_every == 0:
                    self.save_checkpoint()
            self.check_mcn()
        finally:
            self.save_checkpoint()
            if self.pool is not None:
                self.pool.close()
            if self.validator is not None:
                self.validator.close()
        return self.state

    def check_mcn(self, steps: int = 16) -> None:
        """Torque-tracking error of the current MCN against the exact solver, on fresh held-out states
        visited by the current policy (never in the MCN's buffer)."""
        assert self.pool is not None
        request = self._request(steps)
        parts = [o["coordination"] for o in self.pool.rollout(request) if o["coordination"] is not None]
        if parts:
            A, b, tau = (np.concatenate([p[j] for p in parts]) for j in range(3))
            self.mcn_report["final_held_out"] = tracking_error(self.mcn, A, b, tau)
            self.mcn.train()
            self.log(f"MCN on fresh held-out states: {mcn_summary(self.mcn_report['final_held_out'])}")

    def pretrain_mcn(self) -> None:
        assert self.pool is not None
        start = time.perf_counter()
        n = self.config.workers * self.config.envs_per_worker
        steps = max(1, self.config.mcn_pretrain_transitions // n)
        request = RolloutRequest(steps, self.model.state_dict(), self.norm.state_dict(), None, True)
        parts = [o["coordination"] for o in self.pool.rollout(request) if o["coordination"] is not None]
        A, b, tau = (np.concatenate([p[j] for p in parts]) for j in range(3))
        held = min(2000, len(A) // 5)
        self.buffer.add(A[held:], b[held:], tau[held:])
        optimiser = torch.optim.Adam(self.mcn.parameters(), lr=self.config.mcn_pretrain_learning_rate)
        loss = train_mcn(
            self.mcn, optimiser, self.buffer, self.config.mcn_pretrain_steps, 256, self.rng, self.config.mcn_mirror
        )
        self.mcn_report["pretrain"] = {
            "tuples": int(len(A) - held),
            "final_loss": loss,
            "seconds": time.perf_counter() - start,
            "held_out": tracking_error(self.mcn, A[:held], b[:held], tau[:held]),
        }
        self.mcn.train()
        held_out = mcn_summary(self.mcn_report["pretrain"]["held_out"])
        self.log(f"MCN pre-trained on {len(A) - held} tuples: held-out {held_out}")

    def iterate(self) -> None:
        assert self.pool is not None
        c, s = self.config, self.state
        if c.method == 3 and s.phase == 1 and s.iteration >= c.curriculum_switch:
            self._switch_to_method_2()
        t0 = time.perf_counter()
        T = self.steps_per_iteration()
        outs = self.pool.rollout(self._request(T))
        t_sample = time.perf_counter() - t0

        batch = {
            k: np.concatenate([o[k] for o in outs], axis=1)
            for k in ("obs", "actions", "log_prob", "values", "next_values", "rewards", "terminated", "ends")
        }
        scale = self.ppo.reward_scale
        adv, ret = gae_advantages(
            batch["rewards"] * scale,
            batch["values"],
            batch["next_values"],
            batch["terminated"],
            batch["ends"],
            self.ppo.gamma,
            self.ppo.gae_lambda,
        )
        flat = {
            "obs": self.norm(batch["obs"].reshape(-1, self.obs_dim)),
            "actions": batch["actions"].reshape(len(adv.ravel()), -1),
            "log_prob": batch["log_prob"].ravel(),
            "advantages": adv.ravel(),
            "returns": ret.ravel(),
        }
        learning_rate = learning_rate_at(self.ppo, s.iteration, c.iterations)
        for group in self.optimiser.param_groups:
            group["lr"] = learning_rate
        losses = ppo_update(self.model, self.optimiser, flat, self.ppo, self.rng)
        if self.average is not None:
            average_into(self.average, self.model, self.config.policy_average)
        self.norm.update(batch["obs"].reshape(-1, self.obs_dim).astype(float))

        tuples = [o["coordination"] for o in outs if o["coordination"] is not None]
        mcn_loss = float("nan")
        mcn_rms = mcn_unused = float("nan")
        if tuples:
            A, b, tau = (np.concatenate([p[j] for p in tuples]) for j in range(3))
            if s.iteration % 10 == 0:
                check = tracking_error(self.mcn, A[:512], b[:512], tau[:512])
                mcn_rms, mcn_unused = check["mcn_torque_rms_nm"], len(check["muscle_use"]["unused"])
                self.mcn.train()
            self.buffer.add(A, b, tau)
            if c.mcn_steps_per_iteration:
                mcn_loss = train_mcn(
                    self.mcn,
                    self.mcn_optimiser,
                    self.buffer,
                    c.mcn_steps_per_iteration,
                    c.mcn_minibatch,
                    self.rng,
                    c.mcn_mirror,
                )
        elapsed = time.perf_counter() - t0
        episodes = np.concatenate([o["episodes"] for o in outs])
        n_transitions = int(batch["rewards"].size)
        s.iteration += 1
        s.transitions += n_transitions
        s.wall_s += elapsed
        success = float(np.mean(episodes[:, 2] == SUCCESS)) if len(episodes) else float("nan")
        row = {
            "iteration": s.iteration,
            "phase": s.phase,
            "transitions": s.transitions,
            "wall_s": round(s.wall_s, 2),
            "mean_step_reward": float(batch["rewards"].mean()),
            "episodes": len(episodes),
            "mean_episode_return": float(episodes[:, 0].mean()) if len(episodes) else float("nan"),
            "mean_episode_length_s": float(episodes[:, 1].mean() / self.base_env_config.control_hz)
            if len(episodes)
            else float("nan"),
            "success_fraction": success,
            "samples_per_s": n_transitions / elapsed,
            "sampling_share": t_sample / elapsed,
            "policy_std": self.model.log_std.exp().mean().item(),
            "learning_rate": learning_rate,
            "mcn_loss": mcn_loss,
            "mcn_torque_rms_nm": mcn_rms,
            "mcn_unused_muscles": mcn_unused,
            **{k: float(v) for k, v in losses.items()},
            **{k: float(np.mean([o["reward_terms"][k] for o in outs])) for k in outs[0]["reward_terms"]},
        }
        for code, name in enumerate(TERMINATION_REASONS[1:], start=1):
            row[f"ended_{name}"] = int(np.sum(episodes[:, 2] == code)) if len(episodes) else 0
        s.curve.append(row)
        self._maybe_keep_best()
        remaining = (c.iterations - s.iteration) * s.wall_s / s.iteration
        self.log(
            f"it {s.iteration:5d}/{c.iterations} ph{s.phase} | reward/step {row['mean_step_reward']:.3f} | "
            f"ep len {row['mean_episode_length_s']:.2f}s | success {success:.2f} ({len(episodes)} ep) | "
            f"{row['samples_per_s']:.0f} samples/s | std {row['policy_std']:.3f} | mcn {mcn_loss:.4f} | "
            f"ETA {remaining / 60:.0f} min"
        )

    def _request(self, steps: int) -> RolloutRequest:
        """Rollouts of `steps` control steps with the current networks, logging the MCN's tuples."""
        return RolloutRequest(
            steps, self.model.state_dict(), self.norm.state_dict(), self.mcn.state_dict(), True, self.mcn.config
        )

    def _switch_to_method_2(self) -> None:
        best = self.out / "best"
        if (best / "controller.pt").exists():
            self.load_networks(best)
        self._restart_average()
        self.state.phase = 2
        self.state.best_success = self.state.best_validation = -1.0
        self.log(f"curriculum: method 2 from the best method-1 networks at iteration {self.state.iteration}")
        self._start_pool()

    def _maybe_keep_best(self) -> None:
        """Keep the networks of the best training success window, or with validation the best validated."""
        s, c = self.state, self.config
        if self.validator is not None:
            self._validate()
        window = [r for r in s.curve[-c.best_window :] if r["phase"] == s.phase and r["episodes"] > 0]
        if len(window) < min(c.best_window, 5):
            return
        success = float(np.average([r["success_fraction"] for r in window], weights=[r["episodes"] for r in window]))
        if success > s.best_success:
            s.best_success = success
            if self.validator is None:
                save_controller(
                    self.out / "best", self.env_config(), self.ppo, self.shipped_policy(), self.norm, self.mcn
                )

    def _validate(self) -> None:
        """Every validate_every iterations: the networks it would ship (shipped_policy) on the validation set,
        kept if best."""
        s = self.state
        if s.iteration % self.config.validate_every:
            return
        assert self.validator is not None
        candidate = self.out / CANDIDATE_DIR
        save_controller(candidate, self.env_config(), self.ppo, self.shipped_policy(), self.norm, self.mcn)
        start = time.perf_counter()
        success = self.validator.success(candidate)
        s.curve[-1].update({f"validation_{label}": value for label, value in success.items()})
        s.curve[-1]["validation_s"] = time.perf_counter() - start
        score = success[self.config.validation_score]
        kept = score > s.best_validation
        if kept:
            s.best_validation, s.best_validation_iteration = score, s.iteration
            (self.out / "best").mkdir(exist_ok=True)
            shutil.copyfile(candidate / CONTROLLER_FILE, self.out / "best" / CONTROLLER_FILE)
        each = ", ".join(f"{label} {value:.3f}" for label, value in success.items() if label not in ("mean", "worst"))
        self.log(
            f"validation at {s.iteration}: {self.config.validation_score} {score:.3f} ({each}) in "
            f"{s.curve[-1]['validation_s']:.0f} s"
            + (" - kept" if kept else f"; best {s.best_validation:.3f} at {s.best_validation_iteration}")
        )

    def _restart_average(self) -> None:
        """With policy_average, start the average from the current networks (a run's start, a curriculum's
        switch); a resume keeps the checkpoint's."""
        self.average = copy.deepcopy(self.model) if self.config.policy_average else None

    def shipped_policy(self) -> ActorCritic:
        """The networks that are validated, kept and shipped: the averaged ones with policy_average."""
        return self.average if self.average is not None else self.model

    def _write_curve(self) -> None:
        if not self.state.curve:
            return
        path = self.out / CURVE_FILE
        with path.open("w", newline="") as f:
            columns = list(dict.fromkeys(k for row in self.state.curve for k in row))  # a resumed run may add some
            w = csv.DictWriter(f, fieldnames=columns)
            w.writeheader()
            w.writerows(self.state.curve)

    def write_metadata(self, extra: dict | None = None) -> dict:
        s = self.state
        meta = {
            "name": self.out.name,
            "method": self.config.method,
            "commit": s.commits[0] if s.commits else git_commit(),
            "commits": s.commits,
            "iterations": s.iteration,
            "transitions": s.transitions,
            "physics_steps": s.transitions * round(physics_hz() / self.base_env_config.control_hz),
            "wall_time_s": round(s.wall_s, 1),
            "best_training_success": s.best_success,
            "validation": {
                "every": self.config.validate_every,
                "trials": self.validation.trials,
                "seed": self.validation.seed,
                "profiles": [label for label, _ in self.validation.profiles],
                "score": self.config.validation_score,
                "best_score": s.best_validation,
                "best_iteration": s.best_validation_iteration,
            }
            if self.config.validate_every
            else None,
            "train_config": asdict(self.config),
            "ppo_config": asdict(self.ppo),
            "env_config": asdict(self.env_config()),
            **model_record(self.env_config()),  # the model it drives: paper or human, its body, latency, start
            "mcn": self.mcn_report,
            "profile_distribution": asdict(self.profiles) if self.profiles else None,
            "profile": self.profile.model_dump() if self.profile else None,
            **(extra or {}),
        }
        (self.out / "metadata.json").write_text(json.dumps(meta, indent=2))
        return meta


@torch.no_grad()
def average_into(average: torch.nn.Module, current: torch.nn.Module, decay: float) -> None:
    """average <- decay * average + (1 - decay) * current, parameter by parameter (Polyak averaging)."""
    for kept, new in zip(average.parameters(), current.parameters(), strict=True):
        kept.mul_(decay).add_(new, alpha=1.0 - decay)


def mcn_summary(report: dict) -> str:
    """One line of a tracking_error report: torque and excitation errors, unused muscles, mirror error."""
    unused = report["muscle_use"]["unused"]
    return (
        f"torque RMS {report['mcn_torque_rms_nm']:.2f} N m (exact {report['exact_torque_rms_nm']:.2f}), "
        f"excitation RMS difference {report['excitation_rms_difference']:.3f}, "
        f"unused muscles: {', '.join(unused) or 'none'}, mirror RMS {report['mirror']['rms']:.3f}"
    )


def train(
    out: Path,
    config: TrainConfig,
    resume: bool = False,
    init_from: Path | None = None,
    log=print,
    env_config: EnvConfig | None = None,
    profile: MuscleProfile | None = None,
    profiles: ProfileDistribution | None = None,
    validation_profiles: tuple[tuple[str, MuscleProfile], ...] = (),
    ppo: PPOConfig | None = None,
) -> dict:
    """Train (or resume, with the checkpoint's task and profiles) into `out` on `profile`'s muscles (healthy
    by default) or, with config.patient_profiles, over `profiles`; save the final networks as the controller,
    keep `best/`."""
    if resume and (out / CHECKPOINT_FILE).exists():
        trainer = Trainer.resume(out, config.iterations, log)
    else:
        trainer = Trainer(
            out,
            config,
            ppo,
            env_config=env_config,
            init_from=init_from,
            log=log,
            profile=profile,
            profiles=profiles,
            validation_profiles=validation_profiles,
        )
    trainer.run()
    best = out / "best" / "controller.pt"
    if best.exists():
        (out / "controller.pt").write_bytes(best.read_bytes())
    else:
        save_controller(out, trainer.env_config(), trainer.ppo, trainer.shipped_policy(), trainer.norm, trainer.mcn)
    return trainer.write_metadata()
