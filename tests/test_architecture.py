"""The layer contract and the code's style, as CI checks them: ``lint-imports`` (the contract in
pyproject.toml), ``ruff check``, and what an import linter cannot see: the registry's
``"module:Class"`` targets and the subcommand modules named as strings."""

import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _tool(name: str) -> str:
    path = BIN / name if (BIN / name).exists() else shutil.which(name)
    assert path, f"{name} is missing: install the dev extra (scripts/setup.sh ...,dev)"
    return str(path)


def test_import_contract_kept():
    r = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout


def test_ruff_clean():
    r = subprocess.run([_tool("ruff"), "check", "--no-cache", "src", "tests"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def _layer(module: str) -> str:
    return module.split(".")[1]


def test_registry_targets_resolve_in_their_layers():
    from coid.matchers.registry import METHODS, resolve, shipped_weights

    for name, m in METHODS.items():
        if m.network is not None:
            pytest.importorskip("torch_geometric")
        cls = resolve(m.matcher)
        assert _layer(cls.__module__) == "matchers", (name, cls.__module__)
        assert cls.name == name
        if m.network is not None:
            net = resolve(m.network)
            assert _layer(net.__module__) == "models", (name, net.__module__)
            assert hasattr(net, "Config") and cls.arch == name.removesuffix("-nognss")
        if m.learned:  # coid's own weights in core, the networks' in coid_models
            home = "coid_models" if m.network is not None else "checkpoints"
            assert shipped_weights(name).parent.name == home
            assert shipped_weights(name).exists(), name
        else:
            assert isinstance(m.matcher, type) or m.extra, \
                "learning-free matchers are imported eagerly, unless they need an optional extra"
        if m.geometry_weights is not None:
            assert shipped_weights(name, appearance=False).exists(), name


def test_every_subcommand_module_owns_its_parser():
    from coid.cli import COMMANDS

    for name in COMMANDS:
        module = importlib.import_module(name)
        assert callable(module.add_parser), name
        assert name.split(".")[1] in {"data", "matchers", "eval", "train", "sim", "demo", "bench",
                                      "api"}


def test_match_is_a_function_not_a_package():
    code = ("import coid, coid.matchers.base, coid.observation.camera, types; "
            "assert isinstance(coid.match, types.FunctionType), coid.match; "
            "assert isinstance(coid.observe, types.FunctionType), coid.observe")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_ray_is_imported_only_when_used():
    """The contract lets only the executor import Ray; it does so inside the functions that
    use it, so every command but ``--executor ray`` runs without the cluster extra."""
    code = ("import sys, coid.cli, coid.data.executor, coid.sim.cluster, coid.eval.distributed,"
            " coid.eval.protocol, coid.data.shards; coid.cli.build_parser();"
            " print('ray' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_python_dash_m_coid_is_the_coid_command():
    r = subprocess.run([sys.executable, "-m", "coid", "methods"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0].split()[0] == "gnss"
    r = subprocess.run([sys.executable, "-m", "coid", "evaluate", "--no-such-flag"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
