"""`balance bench soak`, very short: the traffic, a job-process kill, a worker kill and a held write lock run
against a real `balance serve`, and the figures come back clean."""

from __future__ import annotations

from app.benchmarks.soak import bench_soak


def test_a_short_soak_loses_no_job_and_gives_no_undeclared_5xx():
    result = bench_soak(6, workers=2, progress=False, jobs_every_s=2)
    assert result["verdict"] == "ok", result
    assert result["requests"] > 50 and result["5xx_undeclared"] == 0
    assert result["jobs_accepted"] >= 2 and result["jobs_lost"] == 0 and result["regions_duplicated"] == 0
    assert len(result["faults"]) >= 3  # each fault tried (a kill is skipped when no worker was busy then)
    assert len(result["server_rss_mb"]["samples"]) >= 2 and result["server_rss_mb"]["max"] > 0
