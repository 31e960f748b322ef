"""What a user without some extra meets: one line naming the fix, exit 2; the core wheel
without the networks' weights; and a fresh core-only install running coid's matchers."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import venv
import zipfile
from pathlib import Path

import numpy as np
import pytest

from coid.data.npz import from_pairs, save
from conftest import make_pair

ROOT = Path(__file__).resolve().parents[1]

# run the command line with some modules made unimportable, as where an extra is missing
HIDE = ("import sys; sys.modules.update(dict.fromkeys({mods!r})); "
        "from coid.cli import main; sys.exit(main({argv!r}))")


def run_without(mods, argv, cwd=None):
    code = HIDE.format(mods=tuple(mods), argv=list(argv))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def pair_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("extras")
    pair = make_pair(seed=0)
    pair.run = "001"
    save(d / "pairs.npz", from_pairs([pair]))
    for side, o in (("a", pair.a), ("b", pair.b)):
        (d / f"{side}.json").write_text(json.dumps({"pos": o.pos.tolist(),
                                                    "features": o.features.tolist()}))
    (d / "proc_s" / "0").mkdir(parents=True)
    (d / "proc_t" / "0").mkdir(parents=True)
    return d


CASES = [  # (modules hidden, the command, the extra its one line must name)
    (("torch",), ["evaluate", "{d}/pairs.npz", "--method", "dmgm"], "nn"),
    (("torch",), ["match", "{d}/a.json", "{d}/b.json", "--method", "dmgm"], "nn"),
    (("torch", "torch_geometric"), ["import-dmgm", "{d}", "{d}/out.npz"], "nn"),
    (("torch",), ["train", str(ROOT / "src/coid/configs/gcn-gm.yaml")], "train"),
    (("yaml",), ["train", str(ROOT / "src/coid/configs/gcn-gm.yaml")], "train"),
    (("torch",), ["fit-coid", "{d}/pairs.npz", "--out", "{d}/w.npz"], "nn"),
    (("sumolib", "libsumo"), ["simulate", "--pairs", "2", "--out", "{d}/sim"], "sim"),
    (("matplotlib",), ["view", "{d}/pairs.npz", "--pair", "0", "--out", "{d}/v.png"], "plot"),
    (("matplotlib",), ["report", "{d}/pairs.npz", "--method", "gnss", "--out", "{d}/rep"],
     "plot"),
]


@pytest.mark.parametrize("mods, argv, extra", CASES, ids=[c[1][0] + "-" + c[0][0] for c in CASES])
def test_a_missing_extra_is_one_line_naming_the_fix(pair_files, mods, argv, extra):
    r = run_without(mods, [a.format(d=pair_files) for a in argv])
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "\r" not in ln]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"needs the '{extra}' extra" in lines[0]
    assert f"bash scripts/setup.sh {extra}" in lines[0] and "pip install coid" not in lines[0]


def test_a_missing_module_outside_every_extra_is_not_disguised(pair_files):
    r = run_without(("scipy",), ["evaluate", f"{pair_files}/pairs.npz", "--method", "gnss"])
    assert r.returncode not in (0, 2) and "Traceback" in r.stderr


def _core_sources(dest: Path) -> Path:
    """The files a core build reads, copied, so that building leaves the checkout as it was."""
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        if (ROOT / name).exists():
            shutil.copy(ROOT / name, dest / name)
    shutil.copytree(ROOT / "src", dest / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    return dest


@pytest.fixture(scope="module")
def core_wheel(tmp_path_factory):
    src = _core_sources(tmp_path_factory.mktemp("core-src"))
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(src),
                        "-w", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = out.glob("*.whl")
    return wheel


@pytest.mark.slow
def test_the_core_wheel_holds_no_network_weights_and_is_small(core_wheel):
    names = zipfile.ZipFile(core_wheel).namelist()
    assert core_wheel.name.startswith("coid_perception-")
    assert not [n for n in names if n.endswith(".pt")]
    assert "coid/checkpoints/coid.npz" in names and "coid/checkpoints/coid-noapp.npz" in names
    assert core_wheel.stat().st_size < 1_000_000, core_wheel.stat().st_size


@pytest.mark.slow
def test_the_models_wheel_holds_every_networks_weights(tmp_path):
    from coid.matchers.registry import METHODS

    src = tmp_path / "models"
    shutil.copytree(ROOT / "models", src, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(src),
                        "-w", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = tmp_path.glob("coid_models-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for name, m in METHODS.items():
        if m.network is not None:
            assert f"coid_models/{m.weights}" in names, name


@pytest.mark.slow
def test_a_core_only_install_runs_the_demo_evaluate_and_match(core_wheel, tmp_path):
    t0 = time.time()
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    # nothing of the checkout on the path: pip would take it for an installed coid-perception
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", str(core_wheel)],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    coid_cmd = [str(env_dir / "bin" / "coid")]

    def coid(*argv):
        return subprocess.run(coid_cmd + list(argv), capture_output=True, text=True, env=env,
                              cwd=tmp_path, timeout=300)

    r = subprocess.run([str(py), "-c", "import torch"], capture_output=True, env=env)
    assert r.returncode != 0, "the core install must not bring torch"
    demo = coid("demo", "--pairs", "200", "--out", str(tmp_path / "demo.npz"))
    assert demo.returncode == 0, demo.stderr
    assert "| coid |" in demo.stdout and "| gnss-consensus |" in demo.stdout
    (note,) = [ln for ln in demo.stdout.splitlines() if ln.startswith("not run:")]
    assert "dmgm" in note and "'nn' extra" in note and "bash scripts/setup.sh nn" in note

    ev = coid("evaluate", str(tmp_path / "demo.npz"), "--method", "coid", "--json")
    assert ev.returncode == 0, ev.stderr
    assert json.loads(ev.stdout)["f1"] > 0.5
    nn = coid("evaluate", str(tmp_path / "demo.npz"), "--method", "dmgm")
    assert nn.returncode == 2 and nn.stderr.count("\n") == 1 and "'nn' extra" in nn.stderr

    pair = make_pair(seed=4)
    for side, o in (("a", pair.a), ("b", pair.b)):
        (tmp_path / f"{side}.json").write_text(json.dumps(
            {"pos": o.pos.tolist(), "pos_world": o.pos_world.tolist(),
             "label": o.label.tolist()}))
    m = coid("match", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--method", "coid")
    assert m.returncode == 0, m.stderr
    answer = json.loads(m.stdout)
    truth = {tuple(p) for p in pair.ground_truth().tolist()}
    assert {(d["a"], d["b"]) for d in answer["matches"]} == truth
    assert np.isfinite(answer["relative_pose"]["t"]).all()
    print(f"core-only install and its three commands: {time.time() - t0:.0f} s")


def test_a_network_without_its_weights_installed_names_the_distribution(monkeypatch, tmp_path):
    pytest.importorskip("torch_geometric")
    from coid.data.types import DataError
    from coid.matchers import get_matcher, registry

    monkeypatch.setattr(registry, "MODELS_PACKAGE", "coid_models_not_installed")
    monkeypatch.setattr(registry, "CHECKOUT_MODELS", tmp_path)
    assert "dmgm" not in registry.available_methods() and "coid" in registry.available_methods()
    with pytest.raises(DataError, match="coid-models distribution.*setup.sh nn"):
        get_matcher("dmgm")
