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
