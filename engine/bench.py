"""`balance bench sim`: physics throughput, open loop and closed loop, on one and on both cores."""

from __future__ import annotations

import multiprocessing as mp
import os
import time

import mujoco
import numpy as np
from mujoco import rollout

from engine.model.compiled import load_model


def _one_thread() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


def raw_rollout_throughput(batch: int = 32, steps: int = 600, threads: int = 1, seed: int = 0) -> float:
    """Open-loop physics steps/s of `mujoco.rollout` with random muscle tensions from upright."""
    m = load_model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("upright").id)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    initial = np.tile(state, (batch, 1))
    control = np.random.default_rng(seed).uniform(0.0, 500.0, (batch, steps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(threads)]
    rollout.rollout(m, datas, initial[:2], control[:2, :10])  # warm-up
    start = time.perf_counter()
    rollout.rollout(m, datas, initial, control)
    return batch * steps / (time.perf_counter() - start)


def closed_loop_throughput(n_envs: int = 64, seconds: float = 5.0, coordinator: str = "mcn", seed: int = 0) -> float:
    """Physics steps/s of the batched environment holding the target posture (PD + muscles +
    coordinator at 600 Hz); environments that end are reset so the batch stays full."""
    _one_thread()
    import torch

    from engine.balance_env import BatchedBalanceEnv
    from engine.coordination import ExactCoordinator, MuscleCoordinationNet, NetworkCoordinator

    torch.manual_seed(seed)
    coord = NetworkCoordinator(MuscleCoordinationNet()) if coordinator == "mcn" else ExactCoordinator()
    env = BatchedBalanceEnv(n_envs, coordinator=coord, seed=seed)
    env.reset()
    target = np.tile(env.config.target_posture, (n_envs, 1))
    env.step(target)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        live = int(env.alive.sum())
        env.step(target)
        steps += live * env.substeps
        if not env.alive.all():
            env.reset(~env.alive)
    return steps / (time.perf_counter() - start)


def _worker(args: tuple[int, float, str, int]) -> float:
    return closed_loop_throughput(*args)


def bench_sim(n_envs: int = 64, seconds: float = 5.0, coordinator: str = "mcn") -> dict:
    raw = max(raw_rollout_throughput(threads=1, seed=s) for s in range(3))
    one = closed_loop_throughput(n_envs, seconds, coordinator)
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        both = sum(pool.map(_worker, [(n_envs, seconds, coordinator, s) for s in range(2)]))
    return {
        "raw_rollout_one_thread_steps_per_s": round(raw),
        "closed_loop_one_core_steps_per_s": round(one),
        "closed_loop_over_raw": round(one / raw, 3),
        "closed_loop_two_cores_steps_per_s": round(both),
        "two_cores_over_one": round(both / one, 3),
        "n_envs_per_process": n_envs,
        "coordinator": "MCN-sized MLP 512-256-256 (untrained)" if coordinator == "mcn" else "exact bounded LSQ",
        "cpu_count": os.cpu_count(),
    }
