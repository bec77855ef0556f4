"""`balance bench sim` and `balance bench train`: physics and training-loop throughput on one and both cores."""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from mujoco import rollout

from engine.model.compiled import load_model, moment_support
from engine.model.constants import physics_hz

if TYPE_CHECKING:
    from engine.cluster import RayCluster
    from engine.trials.episodes import TrialBackend, TrialBatch


def _one_thread() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


def raw_rollout_throughput(batch: int = 128, steps: int = 600, threads: int = 1, seed: int = 0) -> float:
    """Open-loop physics steps/s of `mujoco.rollout` with random muscle tensions from upright.

    128 rollouts of 600 steps: about a second of stepping, long enough that one run's figure is not at the
    mercy of a scheduler hiccup (32 rollouts read anywhere from 57k to 75k steps/s here)."""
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


COORDINATORS = {
    "mcn": "MCN-sized MLP 512-256-256 (untrained), first layer over the inputs that can be nonzero",
    "mcn-all-inputs": "MCN-sized MLP 512-256-256 (untrained), first layer over all 120 inputs",
    "mcn-small": "the clinic controller's MLP 256-128 (untrained; engine.learn.distill), first layer over the "
    "inputs that can be nonzero",
    "exact": "exact bounded LSQ",
}
"""`balance bench sim --coordinator` choices: the muscle coordination of the closed loop."""


def closed_loop_throughput(n_envs: int = 64, seconds: float = 5.0, coordinator: str = "mcn", seed: int = 0) -> float:
    """Physics steps/s of the batched environment holding the target posture (PD + muscles +
    coordinator at 600 Hz); environments that end are reset so the batch stays full."""
    _one_thread()
    import torch

    from engine.sim.balance_env import BatchedBalanceEnv
    from engine.sim.coordination import ExactCoordinator, MCNConfig, MuscleCoordinationNet, NetworkCoordinator

    torch.manual_seed(seed)
    if coordinator == "exact":
        coord = ExactCoordinator()
    elif coordinator == "mcn-small":
        coord = NetworkCoordinator(MuscleCoordinationNet(MCNConfig(hidden=(256, 128))), moment_support())
    else:  # mcn-all-inputs: the first layer over all 120 inputs, the zero ones included
        coord = NetworkCoordinator(MuscleCoordinationNet(), moment_support() if coordinator == "mcn" else None)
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
    # Best of three for every throughput: this VM's timings vary by 10-20% from run to run. The closed loop
    # over raw is the median of three paired runs, each closed loop against the raw rollouts run just before
    # and just after it, so that the VM's drift between runs cancels out of the ratio.
    raws, closed = [raw_rollout_throughput(threads=1, seed=0)], []
    for s in range(3):
        closed.append(closed_loop_throughput(n_envs, seconds, coordinator, seed=s))
        raws.append(raw_rollout_throughput(threads=1, seed=s + 1))
    ratios = [c / (0.5 * (raws[i] + raws[i + 1])) for i, c in enumerate(closed)]
    raw, one = max(raws), max(closed)
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        runs = [[(n_envs, seconds, coordinator, 2 * r + s) for s in range(2)] for r in range(3)]
        both = max(sum(pool.map(_worker, pair)) for pair in runs)
    return {
        "raw_rollout_one_thread_steps_per_s": round(raw),
        "closed_loop_one_core_steps_per_s": round(one),
        "closed_loop_over_raw": round(float(np.median(ratios)), 3),
        "closed_loop_over_raw_each_run": [round(r, 3) for r in ratios],
        "closed_loop_two_cores_steps_per_s": round(both),
        "two_cores_over_one": round(both / one, 3),
        "n_envs_per_process": n_envs,
        "coordinator": COORDINATORS[coordinator],
        "cpu_count": os.cpu_count(),
    }


def bench_train(iterations: int = 5, envs_per_worker: int = 16) -> dict:
    """Whole-loop throughput of `balance train` on both cores, with and without the MCN updates.

    Each variant runs `iterations` PPO iterations after a short MCN pre-training (not timed); the figures
    come from the iterations' own wall time, so sampling, PPO epochs and MCN steps are all inside.
    """
    import tempfile
    from pathlib import Path

    from engine.learn.train import TrainConfig, Trainer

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
        substeps = round(physics_hz() / trainer.base_env_config.control_hz)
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


def rest_exit_agreement(controller: str, trials: int = 200, seed: int = 1) -> dict:
    """How often the early exit at rest gives another outcome than the full 10-s trial (same states)."""
    from engine.region.run import REST_EXIT_S
    from engine.sim.balance_env import TERMINATION_REASONS
    from engine.trials.evaluate import sample_initial_states
    from engine.trials.runner import run_trials_parallel

    initial = sample_initial_states(trials, seed)
    start = time.perf_counter()
    full = run_trials_parallel(controller, initial)
    full_s = time.perf_counter() - start
    start = time.perf_counter()
    early = run_trials_parallel(controller, initial, rest_exit_s=REST_EXIT_S)
    early_s = time.perf_counter() - start
    return {
        "trials": trials,
        "disagreements": int(np.sum(full.success != early.success)),
        "settled_early": int(np.sum(early.reason == TERMINATION_REASONS.index("settled"))),
        "full_wall_s": round(full_s, 1),
        "early_exit_wall_s": round(early_s, 1),
    }


def bench_region(
    controller: str = "trained/method1", trials: int = 1000, seed: int = 0, adaptive_from: str | None = None
) -> dict:
    """Dense and adaptive region timings on both cores, against raw mujoco.rollout on two threads.

    adaptive_from: an adaptive region.json already computed on this machine; its wall time and region are
    used instead of running the search again.
    """
    import json
    from pathlib import Path

    from engine.region.run import compute_region

    start = time.perf_counter()
    dense = compute_region(controller, trials, seed)
    dense_s = time.perf_counter() - start
    physics_steps = float(np.sum(dense["trials"].end_time)) * physics_hz()
    raw_two = max(raw_rollout_throughput(threads=2, seed=s) for s in range(2))
    if adaptive_from:
        adaptive = {"json": json.loads(Path(adaptive_from).read_text())}
        adaptive_s = adaptive["json"]["figures"]["wall_time_s"]
    else:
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
        "rest_exit_agreement": rest_exit_agreement(controller, trials=300),
        "adaptive_vs_reference": _against_reference(controller, adaptive["json"]),
    }


def _against_reference(controller: str, adaptive_json: dict) -> dict | None:
    """IoU of the adaptive region with the controller's shipped dense reference region, if there is one."""
    import json
    from pathlib import Path

    from engine.region.run import compare_adaptive_with_dense

    reference = Path(controller) / "reference" / "region.json"
    if not reference.is_file():
        return None
    return compare_adaptive_with_dense(json.loads(reference.read_text()), adaptive_json)


def moving_knee_xml() -> str:
    """The planar model with OpenSim's moving knee axis: two slides per knee (tibia origin x, z in the femur
    frame) coupled to the knee angle by quartic joint-equality constraints fitted to OpenSim's splines.
    Built for timing the alternative to the hinge; the shipped model keeps the hinge."""
    from engine.model.compiled import model_path
    from engine.model.tables import load_tables

    tables = load_tables()
    q = np.linspace(-2.0944, 0.174533, 200)
    xml = model_path("planar").read_text()
    equality = ""
    for side in ("r", "l"):
        hinge = f'<joint name="knee_angle_{side}" type="hinge" axis="0 -1 0" range="-2.0944 0.174533" />'
        slides = (
            f'<joint name="knee_tx_{side}" type="slide" axis="1 0 0" limited="false" />'
            f'<joint name="knee_ty_{side}" type="slide" axis="0 0 1" limited="false" />'
        )
        xml = xml.replace(hinge, slides + hinge)
        for name in ("tx", "ty"):
            spline = tables.splines[f"knee_{name}"]
            coef = np.polyfit(q, spline(q) - spline(np.zeros(1))[0], 4)[::-1]
            poly = " ".join(f"{c:.8g}" for c in coef)
            equality += f'<joint joint1="knee_{name}_{side}" joint2="knee_angle_{side}" polycoef="{poly}" />'
    return xml.replace("</worldbody>", f"</worldbody><equality>{equality}</equality>")


def bench_knee(steps: int = 6000, repeats: int = 5) -> dict:
    """Physics steps/s of the hinge knee against the moving axis, one thread, the same random muscle
    tensions, measured alternately so that load on the machine affects both alike."""
    from engine.model.compiled import model_path

    variants = {"hinge": model_path("planar").read_text(), "moving_axis": moving_knee_xml()}
    hinge = mujoco.MjModel.from_xml_string(variants["hinge"])
    upright = mujoco.MjData(hinge)
    mujoco.mj_resetDataKeyframe(hinge, upright, hinge.key("upright").id)
    rates: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(repeats):
        for name, xml in variants.items():
            m = mujoco.MjModel.from_xml_string(xml)
            d = mujoco.MjData(m)
            for j in range(hinge.njnt):  # the same upright pose; the knee slides start at 0
                d.qpos[m.joint(hinge.joint(j).name).qposadr[0]] = upright.qpos[hinge.jnt_qposadr[j]]
            tension = np.random.default_rng(0).uniform(0.0, 300.0, (steps // 20 + 1, m.nu))
            start = time.perf_counter()
            for i in range(steps):
                d.ctrl[:] = tension[i // 20]
                mujoco.mj_step(m, d)
            rates[name].append(steps / (time.perf_counter() - start))
    best = {k: max(v) for k, v in rates.items()}
    return {
        "hinge_steps_per_s": round(best["hinge"]),
        "moving_axis_steps_per_s": round(best["moving_axis"]),
        "moving_over_hinge": round(best["moving_axis"] / best["hinge"], 3),
    }


def bench_region_executors(
    controller: str = "trained/method1",
    trials: int = 1000,
    seed: int = 0,
    cluster: RayCluster | None = None,
    cpus: tuple[int, ...] = (1, 2),
) -> dict:
    """`balance bench region --executor ray`: the same dense trials (with the early exit at rest, as
    `balance region` runs them) on Ray - local instances of each of `cpus` CPUs (started and stopped here;
    their start-up is reported apart), or `cluster` if given - each right after the local pool of 2 processes.

    Each figure is the wall time of a region's simulation as a job sees it: opening the runner (the pool's
    processes, or the connection and the object store), the probe trial of the early exit and the trials.
    Ray's per-task overhead is measured on empty tasks; the chunk seconds are measured inside the tasks, so
    that the rest of a run's wall time is the back end's. The projection for larger clusters is built from
    these figures by `project_cluster`.
    """
    from engine.cluster import RayCluster
    from engine.trials.evaluate import sample_initial_states
    from engine.trials.local import LocalPool

    initial = sample_initial_states(trials, seed)
    _timed_dense(controller, initial[:50], seed, LocalPool(2))  # warm-up: caches and compiled kernels loaded
    result: dict = {"controller": controller, "trials": trials}
    targets = (
        [(f"ray_{cluster.address}", cluster)]
        if cluster
        else [(f"ray_{n}_cpu", RayCluster("local", local_cpus=n)) for n in cpus]
    )
    for label, target in targets:
        start = time.perf_counter()
        target.connect()  # before Ray is imported here: a 'local' instance stays on loopback
        cluster_start_s = time.perf_counter() - start
        import ray

        from engine.trials.ray_backend import RayTrials

        overhead = _ray_task_overhead()
        # The local pool right before Ray (the Ray instance idle meanwhile): this machine's speed drifts by
        # 10-20% from minute to minute, so each ratio compares two neighbouring runs.
        local, local_batch = _timed_dense(controller, initial, seed, LocalPool(2))
        backend = RayTrials(target)
        figures, batch = _timed_dense(controller, initial, seed, backend)
        figures |= {
            "cpus": target.cpus(),
            "cluster_start_s": round(cluster_start_s, 2),
            "local_pool_2_processes": local,
            "over_local_pool": round(figures["trials_per_s"] / local["trials_per_s"], 3),
            "run_over_local_pool": round(figures["run_trials_per_s"] / local["run_trials_per_s"], 3),
            "outcomes_differing_from_local": int(np.sum(batch.reason != local_batch.reason)),
            "identical_to_local": bool(
                np.array_equal(batch.reason, local_batch.reason)
                and np.array_equal(batch.end_time, local_batch.end_time)
            ),
            **overhead,
        }
        result[label] = figures
        if cluster is None:
            ray.shutdown()
    one = result.get("ray_1_cpu")
    if one is not None:
        result["projection"] = project_cluster(
            local_batch.end_time,
            one["chunk_s"][0],
            overhead_s=one["run_s"] - one["chunk_s"][0],
            open_s=one["open_s"],
            probe_s=one["probe_s"],
        )
    result["load_average_1min"] = round(os.getloadavg()[0], 2)
    return result


def _timed_dense(controller: str, initial: np.ndarray, seed: int, backend: TrialBackend) -> tuple[dict, TrialBatch]:
    from engine.region.run import REST_EXIT_S
    from engine.trials.runner import TrialRunner

    start = time.perf_counter()
    with TrialRunner(controller, rest_exit_s=REST_EXIT_S, backend=backend) as runner:
        opened = time.perf_counter()
        _ = runner.rest_exit
        probed = time.perf_counter()
        batch = runner.run(initial, keep_trajectories=True, seed=seed)
        ran = time.perf_counter()
        chunks = backend.chunk_state()["seconds"] if hasattr(backend, "chunk_state") else {}
    wall = ran - start
    figures = {
        "chunks": backend.width,
        "wall_s": round(wall, 2),
        "open_s": round(opened - start, 2),
        "probe_s": round(probed - opened, 2),
        "run_s": round(ran - probed, 2),
        "trials_per_s": round(len(initial) / wall, 2),
        "run_trials_per_s": round(len(initial) / (ran - probed), 2),
    }
    if chunks:
        figures["chunk_s"] = [round(chunks[i], 2) for i in sorted(chunks)]
    return figures, batch


def _ray_task_overhead(tasks: int = 200) -> dict:
    """Round trip of an empty Ray task, one at a time (ms), and empty tasks per second submitted together."""
    import ray

    noop = ray.remote(num_cpus=1)(_noop)
    ray.get([noop.remote() for _ in range(8)])  # workers up
    start = time.perf_counter()
    for _ in range(tasks):
        ray.get(noop.remote())
    round_trip = (time.perf_counter() - start) / tasks
    start = time.perf_counter()
    ray.get([noop.remote() for _ in range(5 * tasks)])
    rate = 5 * tasks / (time.perf_counter() - start)
    return {"empty_task_round_trip_ms": round(1000 * round_trip, 2), "empty_tasks_per_s": round(rate)}


def _noop() -> None:
    return None


def batch_makespan(durations: np.ndarray, n_envs: int) -> float:
    """Time for one refilling batch of n_envs slots to run trials of these durations in order (a trial
    starts in the first slot to free up): a chunk's wall time in trial-seconds."""
    import heapq

    slots = [0.0] * min(n_envs, len(durations))
    for d in durations:
        heapq.heappush(slots, heapq.heappop(slots) + float(d))
    return max(slots) if slots else 0.0


def project_cluster(
    end_times: np.ndarray,
    one_chunk_s: float,
    overhead_s: float,
    open_s: float,
    probe_s: float,
    cores: tuple[int, ...] = (8, 32, 128),
    region_trials: int = 10_000,
    profiles: int = 100,
    n_envs: int = 64,
    seed: int = 0,
) -> dict:
    """Projected wall time of a dense region of `region_trials` trials, and of a sweep of `profiles` such
    regions, on clusters of `cores` CPUs, from one measured Ray chunk.

    Assumptions: a batch step costs the same on every core (that of the measured chunk: its seconds over its
    makespan in trial-seconds, with every slot counted busy or not); trial lengths are drawn from the measured
    trials (a weaker profile falls sooner, so this overstates its region); each run pays the measured
    back-end overhead (scheduling, transfers, the per-run part of the wall time outside the chunk) and each
    job the measured runner start and probe trial; no node is lost; the network moves the results (a few MB
    a run) in negligible time."""
    rng = np.random.default_rng(seed)
    step_s = one_chunk_s / batch_makespan(end_times, n_envs)  # s of wall time per trial-second of a batch
    durations = rng.choice(end_times, region_trials)
    out: dict = {
        "batch_seconds_per_trial_second": round(step_s, 5),
        "per_run_overhead_s": round(overhead_s, 2),
        "per_job_start_s": round(open_s + probe_s, 2),
    }

    def region(chunks: int) -> tuple[float, float]:
        """(wall s, share of the batch slots busy) of one region cut into `chunks` chunks."""
        size = -(-region_trials // chunks)
        slowest = max(batch_makespan(durations[i : i + size], n_envs) for i in range(0, region_trials, size))
        busy = float(durations.sum()) / (chunks * min(n_envs, size) * slowest)
        return open_s + probe_s + overhead_s + slowest * step_s, busy

    one_core, _ = region(1)
    for c in cores:
        spread, busy = region(c)  # one region across every core, regions one after another
        side_by_side = -(-profiles // c) * one_core  # one region per core, c regions at once
        out[f"{c}_cores"] = {
            "region_s": round(spread, 1),
            "busy_slots": round(busy, 3),
            "sweep_regions_in_turn_h": round(profiles * spread / 3600, 2),
            "sweep_regions_side_by_side_h": round(side_by_side / 3600, 2),
        }
    out["one_core_region_s"] = round(one_core, 1)
    return out
