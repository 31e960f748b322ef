"""The Ray executor on a local Ray of 2 CPUs: simulate and evaluate give the local numbers, a
worker killed mid-run is retried, a stopped run resumes."""

from __future__ import annotations

import io
import json
import os
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("threadpoolctl")

from coid.data import executor, npz  # noqa: E402

SRC = str(Path(__file__).parents[1] / "src")
CRASH = 3  # every Ray simulation here loses shard 3's first worker


@pytest.fixture(scope="module")
def local_ray():
    env = {"PYTHONPATH": os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")]),
           "COID_TEST_CRASH_SHARD": str(CRASH)}  # the workers' environment, not this process's
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": env})
    yield
    ray.shutdown()


def _same(a: dict, b: dict):
    assert set(a) == set(b)
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_simulate_on_ray_equals_local_after_a_crashed_worker_and_resumes(local_ray, tmp_path,
                                                                         capsys):
    pytest.importorskip("open3d")
    pytest.importorskip("libsumo")
    from coid.sim.generate import SimConfig, generate, plan

    cfg = SimConfig(scenarios=["tee", "cross"], pairs=8, pairs_per_run=1, seed=5,
                    warmup_s=20.0, sensor={"width": 320, "height": 180})
    local = generate(cfg, tmp_path / "local", progress=False)
    with executor.use("ray"):
        res = generate(cfg, tmp_path / "ray", progress=True, executor="ray")
    assert local["complete"] and res["complete"] and res["shards_written"] == 8
    assert "8/8" in capsys.readouterr().err  # the bar ends at every pair, counted once
    assert sorted(s["run"] for s in res["shards"]) == [s.run for s in plan(cfg)]  # each once
    assert (tmp_path / "ray" / f".crashed-{CRASH}").exists()  # the worker did die once
    _same(npz.to_arrays(npz.load(tmp_path / "ray")), npz.to_arrays(npz.load(tmp_path / "local")))

    # a stopped run: two shards missing, one half written, no manifest yet
    shards = [tmp_path / "ray" / s.relpath for s in plan(cfg)]
    for p in (*shards[5:7], *(tmp_path / "ray").rglob("manifest.json")):
        p.unlink()
    Path(str(shards[5]) + ".partial").write_bytes(b"PK\x03\x04 half a zip")
    kept = {p: p.stat().st_mtime_ns for p in shards if p.exists()}
    with executor.use("ray"):
        again = generate(cfg, tmp_path / "ray", progress=False, executor="ray")
    assert again["complete"] and sorted(s["run"] for s in again["shards"]) == ["0005", "0006"]
    assert all(p.stat().st_mtime_ns == t for p, t in kept.items())
    assert not list((tmp_path / "ray").rglob("*.partial"))
    _same(npz.to_arrays(npz.load(tmp_path / "ray")), npz.to_arrays(npz.load(tmp_path / "local")))


def _table(path, *extra) -> list[dict]:
    from coid.cli import main

    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["table", str(path), "--calibrate-runs", "000-002", "--runs", "003-099",
                     "--method", "gnss", "--method", "coid-nognss-track", "--json",
                     *extra]) == 0
    rows = json.loads(out.getvalue())
    for r in rows:
        r.pop("pairs_per_s")  # timings aside
    return rows


def test_table_on_ray_equals_local(local_ray, tmp_path):
    from coid.sim.synthetic import write_dataset

    write_dataset(tmp_path / "syn.npz", 400, seed=1)  # two chunks of the engine's 256 pairs
    local = _table(tmp_path / "syn.npz")
    assert _table(tmp_path / "syn.npz", "--executor", "ray") == local


def test_chunks_keep_runs_whole_for_a_tracking_matcher():
    from coid.eval.distributed import chunk_bounds

    runs = np.array(list("aaabbbbcc" "a"))  # run a comes back at the end
    assert chunk_bounds(runs, 4, False) == [(0, 4), (4, 8), (8, 10)]
    assert chunk_bounds(runs, 2, True) == [(0, 10)]
    assert chunk_bounds(np.array(list("aaabbbbcc")), 2, True) == [(0, 3), (3, 7), (7, 9)]


def test_network_evaluation_on_ray_equals_local(local_ray):
    pytest.importorskip("torch")
    from coid.eval.protocol import evaluate
    from coid.matchers.registry import get_matcher
    from coid.sim.synthetic import generate_pairs

    pairs = generate_pairs(24, seed=2)
    local = evaluate(get_matcher("dmgm"), pairs, n_boot=50, show=False).summary
    with executor.use("ray"):
        on_ray = evaluate(get_matcher("dmgm"), pairs, n_boot=50, show=False).summary
    local.pop("pairs_per_s")
    on_ray.pop("pairs_per_s")
    assert on_ray == local
