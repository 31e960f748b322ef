"""coid report on a small synthetic set: every section, every figure, the same numbers twice."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from coid.cli import main  # noqa: E402
from coid.data.npz import from_pairs, save  # noqa: E402
from coid.eval.sections import SECTIONS  # noqa: E402
from coid.sim.synthetic import generate_pairs  # noqa: E402

METHODS = ["gnss", "gnss-consensus", "geometric-nognss", "hog"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    path = tmp_path_factory.mktemp("report") / "syn.npz"
    save(path, from_pairs(generate_pairs(60, seed=3, n_runs=6)))
    return path


@pytest.fixture(scope="module")
def made(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "a"
    assert report(data, out, seed=4) == 0
    return out


def report(data, out, seed=0, extra=(), methods=METHODS):
    argv = ["report", str(data), "--runs", "003-005", "--calibrate-runs", "000-002",
            "--out", str(out), "--seed", str(seed), "--sweep-max-pairs", "16", "--n-boot", "50",
            "--depth-levels", "0,0.5,1", "--gnss-levels", "0,1.2,3", "--qualitative", "2",
            "--no-progress", *extra]
    for m in methods:
        argv += ["--method", m]
    return main(argv)


def stable(numbers: dict) -> dict:
    """report.json without the timings."""
    numbers = json.loads(json.dumps(numbers))
    numbers.pop("seconds")
    for m in numbers["methods"].values():
        m.pop("latency_ms")
        m["summary"].pop("pairs_per_s")
    return numbers


def test_report_has_every_section_and_figure(made):
    out = made
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    for title in SECTIONS:
        assert f"\n## {title}" in md, title
        assert f"<h2>{title}</h2>" in html, title
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    names = {p.split("/")[-1] for p in images}
    for fig in ("pr_curves.png", "depth_noise.png", "gnss_noise.png", "threshold.png",
                "reliability.png", "pose_cdf.png"):
        assert fig in names
    assert sum(n.startswith("pair_") for n in names) == 2
    for rel in images:
        assert (out / rel).stat().st_size > 10_000
    assert html.count("data:image/png;base64,") == len(images)  # embedded, same content
    for m in METHODS:
        assert f"`{m}`" in md
    numbers = json.loads((out / "report.json").read_text())
    g = numbers["methods"]["gnss"]
    assert len(g["depth"]["f1"]) == 3 and len(g["gnss"]["f1"]) == 3
    assert numbers["methods"]["hog"]["gnss"]["flat"]  # no GNSS input: one pass for all levels
    pose = {n: m["summary"].get("pose") for n, m in numbers["methods"].items()}
    assert pose["gnss"] is None and pose["hog"] is None  # they estimate no pose
    assert pose["gnss-consensus"]["n_pairs"] > 0 and "2m_2deg" in pose["geometric-nognss"][
        "success"]
    for m in numbers["methods"].values():
        lo, hi = m["summary"]["ci95"]["f1"]
        assert lo <= m["summary"]["f1"] + 1e-9 and m["summary"]["f1"] <= hi + 1e-9


def test_same_seed_same_numbers(data, made, tmp_path):
    assert report(data, tmp_path / "b", seed=4) == 0
    a = json.loads((made / "report.json").read_text())
    b = json.loads((tmp_path / "b" / "report.json").read_text())
    assert stable(a) == stable(b)


def test_sweeps_can_leave_methods_out(data, tmp_path):
    out = tmp_path / "s"
    assert report(data, out, extra=["--sweep-method", "gnss", "--qualitative", "0",
                                    "--protocol", "authors"], methods=["gnss", "hog"]) == 0
    numbers = json.loads((out / "report.json").read_text())
    assert numbers["methods"]["gnss"]["depth"] is not None
    assert numbers["methods"]["hog"]["depth"] is None
    md = (out / "report.md").read_text()
    assert "Not swept" in md
    # --protocol authors: one more Table II column; the rest stays on coid's protocol
    assert "| F1 authors |" in md
    g = numbers["methods"]["gnss"]
    assert g["authors_protocol"]["threshold_source"] == "chosen on the report set, not held out"
    assert g["summary"]["threshold_source"].startswith("calibrated on runs")


def test_report_says_when_matplotlib_is_missing(data, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert report(data, tmp_path / "m") == 2
    err = capsys.readouterr().err
    assert "matplotlib" in err and "plot" in err


def test_threshold_scan_agrees_with_the_protocol_s_fit():
    from coid.data.npz import PairSet
    from coid.eval import studies
    from coid.eval.protocol import fit_threshold, prepare_all, scan
    from coid.matchers.registry import get_matcher

    ps = PairSet(from_pairs(generate_pairs(40, seed=5)), feature_dim=None)
    m = get_matcher("gnss")
    pairs, prepared, _ = prepare_all(m, ps, "", show=False)
    grid = np.asarray(m.grid())
    counts = scan(m, prepared, [p.ground_truth() for p in pairs], grid)
    curve = studies.threshold_curve(counts, np.array([p.run for p in pairs]), grid, 50, 0)
    fit = fit_threshold(m, pairs, prepared)
    assert curve["best"] == fit["threshold"]
    np.testing.assert_allclose(curve["prf"][:, 2], fit["grid_f1"])
    assert (curve["lo"][:, 2] <= curve["prf"][:, 2] + 1e-9).all()


def test_threshold_curve_and_the_fit_share_one_pick_first_on_ties():
    from coid.eval import studies
    from coid.eval.protocol import best_on_grid

    # [T=3, P=2, 3] counts (correct, retrieved, truth): thresholds 0.2 and 0.5 tie at F1 0.8
    counts = np.array([[[0, 4, 3], [2, 2, 2]], [[2, 3, 3], [2, 2, 2]], [[3, 4, 3], [1, 1, 2]]])
    grid = np.array([0.1, 0.2, 0.5])
    threshold, f1, prf = best_on_grid(counts, grid)
    assert threshold == 0.2 and f1 == pytest.approx(0.8)
    curve = studies.threshold_curve(counts, np.array(["1", "2"]), grid, 20, 0)
    assert (curve["best"], curve["best_f1"]) == (threshold, f1)
    np.testing.assert_array_equal(curve["prf"], prf)
