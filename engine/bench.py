"""`balance bench sim` and `balance bench train`: physics and training-loop throughput on one and both cores."""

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


def bench_train(iterations: int = 5, envs_per_worker: int = 16) -> dict:
    """Whole-loop throughput of `balance train` on both cores, with and without the MCN updates.

    Each variant runs `iterations` PPO iterations after a short MCN pre-training (not timed); the figures
    come from the iterations' own wall time, so sampling, PPO epochs and MCN steps are all inside.
    """
    import tempfile
    from pathlib import Path

    from engine.train import TrainConfig, Trainer

    result: dict = {"iterations": iterations, "workers": 2, "envs_per_worker": envs_per_worker}
    for label, mcn_steps in (("with_mcn_updates", 48), ("without_mcn_updates", 0)):
        config = TrainConfig(
            iterations=iterations,
            envs_per_worker=envs_per_worker,
            mcn_pretrain_transitions=512,
            mcn_pretrain_steps=20,
            mcn_steps_per_iteration=mcn_steps,
            checkpoint_every=10**6,
        )
        with tempfile.TemporaryDirectory() as tmp:
            trainer = Trainer(Path(tmp), config, log=lambda *_: None)
            state = trainer.run()
        substeps = round(600 / trainer.base_env_config.control_hz)
        per_s = state.transitions / state.wall_s
        result[label] = {
            "policy_transitions_per_s": round(per_s),
            "physics_steps_per_s": round(per_s * substeps),
            "sampling_share": round(float(np.mean([r["sampling_share"] for r in state.curve])), 3),
        }
    return result


def bench_margins(region_json: dict, states: int = 1_000_000, seed: int = 0) -> dict:
    """BR-margin queries per second on one core for a region.json's BR."""
    _one_thread()
    from engine.region.geometry import from_geojson
    from engine.region.margins import RegionMargin

    omega = region_json["figures"]["omega_per_s"]
    region = from_geojson(region_json["polygons"]["br"])
    start = time.perf_counter()
    prepared = RegionMargin.build(region, omega)
    build_s = time.perf_counter() - start
    lo_x, lo_y, hi_x, hi_y = region.bounds
    pad_x, pad_y = 0.5 * (hi_x - lo_x), 0.5 * (hi_y - lo_y)
    query = np.random.default_rng(seed).uniform([lo_x - pad_x, lo_y - pad_y], [hi_x + pad_x, hi_y + pad_y], (states, 2))
    start = time.perf_counter()
    prepared.signed_distance(query)
    query_s = time.perf_counter() - start
    return {"states": states, "states_per_s": round(states / query_s), "prepare_s": round(build_s, 3)}


def bench_region(controller: str = "trained/method1", trials: int = 1000, seed: int = 0) -> dict:
    """Dense and adaptive region timings on both cores, against raw mujoco.rollout on two threads."""
    from engine.region.run import compute_region

    start = time.perf_counter()
    dense = compute_region(controller, trials, seed)
    dense_s = time.perf_counter() - start
    physics_steps = float(np.sum(dense["trials"].end_time)) * 600.0
    raw_two = max(raw_rollout_throughput(batch=64, threads=2, seed=s) for s in range(2))
    start = time.perf_counter()
    adaptive = compute_region(controller, 0, seed, strategy="adaptive")
    adaptive_s = time.perf_counter() - start
    dense_rate = physics_steps / dense_s
    return {
        "controller": controller,
        "dense_trials": trials,
        "dense_wall_s": round(dense_s, 1),
        "dense_trials_per_s": round(trials / dense_s, 2),
        "dense_physics_steps_per_s": round(dense_rate),
        "raw_rollout_two_threads_steps_per_s": round(raw_two),
        "dense_over_raw": round(dense_rate / raw_two, 3),
        "projected_10000_trials_min": round(10000 / (trials / dense_s) / 60, 1),
        "adaptive_wall_s": round(adaptive_s, 1),
        "adaptive_simulations": adaptive["json"]["figures"]["trials"],
        "margins": bench_margins(dense["json"]),
    }
