"""DMGM training as two CPU processes under torchrun (gloo), the same entry point as one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("torch_geometric")


def test_torchrun_two_cpu_processes(tmp_path):
    script = Path(__file__).parent / "scripts" / "ddp_tiny.py"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).parents[1] / "src"), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                        "--nproc_per_node=2", str(script), str(tmp_path)], env=env,
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "EPOCHS 2" in r.stdout
    assert (tmp_path / "run" / "last.pt").exists()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_torchrun_two_nodes_by_c10d_rendezvous(tmp_path):
    """Two torchrun launchers stand for two nodes of one job: ``--nnodes 2`` meet at a c10d
    rendezvous (on a cluster, the endpoint is the first node's host), one process each."""
    script = Path(__file__).parent / "scripts" / "ddp_tiny.py"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).parents[1] / "src"), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "2",
           "--nproc-per-node", "1", "--rdzv-backend", "c10d",
           "--rdzv-endpoint", f"127.0.0.1:{_free_port()}", "--rdzv-id", "coid-test",
           str(script), str(tmp_path)]
    # each node's output to a file: with pipes, one node blocked on a full stderr pipe while the
    # other is being read holds both at torchrun's exit barrier
    logs = [(tmp_path / f"node{k}.out", tmp_path / f"node{k}.err") for k in range(2)]
    files = [(open(o, "w"), open(e, "w")) for o, e in logs]
    nodes = [subprocess.Popen(cmd, env=env, stdout=o, stderr=e, text=True) for o, e in files]
    try:
        for n in nodes:
            n.wait(timeout=240)
    finally:
        for n in nodes:
            if n.poll() is None:
                n.kill()
        for o, e in files:
            o.close()
            e.close()
    outs = [(o.read_text(), e.read_text()) for o, e in logs]
    for n, (_, err) in zip(nodes, outs):
        assert n.returncode == 0, err[-2000:]
    assert sum("EPOCHS 2" in out for out, _ in outs) == 1  # rank 0 ran on one of the nodes
    assert (tmp_path / "run" / "last.pt").exists()
