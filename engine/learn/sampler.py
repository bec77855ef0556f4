"""Rollout workers: spawned processes, each stepping its own batched environment with a copy of the networks.

The trainer sends each worker the current CPN, observation normaliser and MCN; the worker runs T control
steps on its N environments (resetting the ones that end) and sends back (T, N) arrays, the episodes that
finished, and the MCN training tuples it logged. Inside `engine.cluster.use_cluster` the workers are Ray
actors instead, one CPU each, anywhere on the cluster, with the same seeds.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Protocol

import numpy as np
import torch

from engine.cluster import ClusterError, RayCluster, current_cluster
from engine.control.controller import action_to_targets
from engine.control.policy import ActorCritic, PPOConfig, RunningNorm
from engine.model.compiled import moment_support
from engine.processes import die_with_parent, single_thread_torch
from engine.sim.balance_env import TERMINATION_REASONS, BatchedBalanceEnv, EnvConfig
from engine.sim.coordination import ExactCoordinator, MCNConfig, MuscleCoordinationNet, NetworkCoordinator
from engine.sim.muscles import MuscleParameters
from engine.sim.profiles import ProfileDistribution

SUCCESS = TERMINATION_REASONS.index("time_limit")


@dataclass(frozen=True)
class RolloutRequest:
    steps: int
    policy: dict  # ActorCritic state_dict
    norm: dict  # RunningNorm state
    mcn: dict | None  # MuscleCoordinationNet state_dict; None: the exact coordinator
    log_coordination: bool
    mcn_config: MCNConfig = field(default_factory=MCNConfig)  # the architecture of `mcn`


class RolloutWorker:
    """The in-process half: one batched environment and the networks that act in it."""

    def __init__(
        self,
        env_config: EnvConfig,
        ppo_config: PPOConfig,
        n_envs: int,
        seed: int,
        muscles: MuscleParameters | None = None,
        profiles: ProfileDistribution | None = None,
    ):
        torch.manual_seed(seed)
        self.env_config, self.ppo_config = env_config, ppo_config
        self.env = BatchedBalanceEnv(n_envs, env_config, ExactCoordinator(), muscles, seed, profiles)
        self.model = ActorCritic(self.env.observation_dim, self.env.action_dim, ppo_config.hidden)
        self.mcn = MuscleCoordinationNet()
        self.obs = self.env.reset()
        self.episode_return = np.zeros(n_envs)
        self.episode_length = np.zeros(n_envs, dtype=int)

    def rollout(self, request: RolloutRequest) -> dict:
        env = self.env
        self.model.load_state_dict(request.policy)
        norm = RunningNorm.from_state_dict(request.norm)
        if request.mcn is None:
            if not isinstance(env.coordinator, ExactCoordinator):
                env.coordinator = ExactCoordinator()
        else:
            if self.mcn.config != request.mcn_config:
                self.mcn = MuscleCoordinationNet(request.mcn_config)
            self.mcn.load_state_dict(request.mcn)
            env.coordinator = NetworkCoordinator(self.mcn, moment_support(env.config.pelvis_joint))
        env.coordination_log = [] if request.log_coordination else None

        T, N = request.steps, env.n_envs
        out = {
            "obs": np.zeros((T, N, env.observation_dim), np.float32),
            "actions": np.zeros((T, N, env.action_dim), np.float32),
            "log_prob": np.zeros((T, N), np.float32),
            "values": np.zeros((T, N), np.float32),
            "next_values": np.zeros((T, N), np.float32),
            "rewards": np.zeros((T, N), np.float32),
            "terminated": np.zeros((T, N), bool),
            "ends": np.zeros((T, N), bool),
        }
        episodes: list[tuple[float, int, int]] = []  # return, length, reason
        terms_sum: dict[str, float] = {}
        for t in range(T):
            obs_n = torch.as_tensor(norm(self.obs), dtype=torch.float32)
            with torch.inference_mode():
                action, log_prob, value = self.model.act(obs_n)
            action = action.numpy()
            out["obs"][t], out["actions"][t] = self.obs, action
            out["log_prob"][t], out["values"][t] = log_prob.numpy(), value.numpy()
            targets = action_to_targets(action.astype(float), self.env_config, self.ppo_config)
            obs, reward, terminated, truncated, info = env.step(targets)
            with torch.inference_mode():
                next_value = self.model.value(torch.as_tensor(norm(obs), dtype=torch.float32))[:, 0]
            ended = terminated | truncated
            out["next_values"][t], out["rewards"][t] = next_value.numpy(), reward
            out["terminated"][t], out["ends"][t] = terminated, ended
            for name in ("r_posture", "r_torque", "r_upright", "r_xcom", "r_action_rate"):
                terms_sum[name] = terms_sum.get(name, 0.0) + float(info[name].sum())
            self.episode_return += reward
            self.episode_length += 1
            for i in np.flatnonzero(ended):
                episodes.append((float(self.episode_return[i]), int(self.episode_length[i]), int(info["reason"][i])))
            self.episode_return[ended] = 0.0
            self.episode_length[ended] = 0
            self.obs = env.reset(ended) if ended.any() else obs
        log = env.coordination_log or []
        out["coordination"] = tuple(np.concatenate([entry[j] for entry in log]) for j in range(3)) if log else None
        out["episodes"] = np.array(episodes, dtype=float).reshape(-1, 3)
        out["reward_terms"] = {k: v / (T * N) for k, v in terms_sum.items()}
        env.coordination_log = None
        return out


def _worker_main(conn: Connection, args: tuple) -> None:
    die_with_parent()
    single_thread_torch()
    worker = RolloutWorker(*args)
    while True:
        request = conn.recv()
        if request is None:
            break
        conn.send(worker.rollout(request))
    conn.close()


def rollout_worker_args(
    n_workers: int,
    env_config: EnvConfig,
    ppo_config: PPOConfig,
    envs_per_worker: int,
    seed: int,
    muscles: MuscleParameters | None = None,
    profiles: ProfileDistribution | None = None,
) -> list[tuple]:
    """RolloutWorker's arguments for each of n_workers workers: worker w is seeded seed + 1000 w."""
    return [(env_config, ppo_config, envs_per_worker, seed + 1000 * w, muscles, profiles) for w in range(n_workers)]


class SamplerPool:
    """Spawned RolloutWorkers, one per entry of `worker_args` (rollout_worker_args); rollout() runs them all at
    once and returns their outputs."""

    def __init__(self, worker_args: list[tuple]):
        ctx = mp.get_context("spawn")
        self.connections: list[Connection] = []
        self.processes = []
        for args in worker_args:
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker_main, args=(child, args), daemon=True)
            p.start()
            self.connections.append(parent)
            self.processes.append(p)

    def rollout(self, request: RolloutRequest) -> list[dict]:
        for c in self.connections:
            c.send(request)
        return [c.recv() for c in self.connections]

    def close(self) -> None:
        for c in self.connections:
            with contextlib.suppress(BrokenPipeError, OSError):
                c.send(None)
        for p in self.processes:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()


class Sampler(Protocol):
    """What the trainer needs of its rollout workers: one rollout of each with the same request, in order."""

    def rollout(self, request: RolloutRequest) -> list[dict]: ...

    def close(self) -> None: ...


class _RolloutActor(RolloutWorker):
    """A RolloutWorker as a Ray actor: one torch thread, as in a spawned worker."""

    def __init__(self, *args) -> None:
        single_thread_torch()
        super().__init__(*args)


class RaySamplerPool:
    """RolloutWorkers as Ray actors (one CPU each) on `cluster`, one per entry of `worker_args` (see
    rollout_worker_args: the seeds SamplerPool gives its processes). An actor whose process dies is restarted
    once with a fresh environment, and its rollout is run again there."""

    def __init__(self, cluster: RayCluster, worker_args: list[tuple]):
        import ray

        cluster.connect()
        if len(worker_args) > cluster.cpus():
            raise ClusterError(
                f"{cluster.source} {cluster.address!r}: {len(worker_args)} rollout workers need as many CPUs; "
                f"the cluster has {cluster.cpus()}"
            )
        actor = ray.remote(num_cpus=1, max_restarts=1, max_task_retries=1)(_RolloutActor)
        self.actors = [actor.remote(*args) for args in worker_args]

    def rollout(self, request: RolloutRequest) -> list[dict]:
        import ray

        shared = ray.put(request)
        return ray.get([a.rollout.remote(shared) for a in self.actors])

    def close(self) -> None:
        import ray

        for a in self.actors:
            ray.kill(a)
        self.actors = []


def start_sampler(worker_args: list[tuple]) -> Sampler:
    """Rollout workers (rollout_worker_args) on the current cluster (engine.cluster.use_cluster), else spawned
    processes here."""
    cluster = current_cluster()
    return SamplerPool(worker_args) if cluster is None else RaySamplerPool(cluster, worker_args)
