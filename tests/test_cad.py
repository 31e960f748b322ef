"""On the paper's real validation data, where ../shared/data/cad/ is present (it is in CI)."""

import numpy as np
import pytest

from coid.cli import main
from coid.data import load
from coid.eval.protocol import evaluate
from coid.matchers import get_matcher
from conftest import CAD_DIR, need_cad


def test_import_dmgm_sample_equals_the_npz(tmp_path):
    need_cad()
    pytest.importorskip("torch_geometric")
    out = tmp_path / "sample.npz"
    assert main(["import-dmgm", str(CAD_DIR / "dmgm-format-sample"), str(out)]) == 0
    got = np.load(out)
    ref = np.load(CAD_DIR / "cad-val.npz")
    n_obj = int(ref["graph_ptr"][16])
    np.testing.assert_array_equal(got["graph_ptr"], ref["graph_ptr"][:17])
    np.testing.assert_array_equal(got["graph_name"], ref["graph_name"][:16])
    np.testing.assert_array_equal(got["pair_id"], ref["pair_id"][:8])
    for k in ("x", "pos", "pos_world", "pix", "label", "actor_id"):
        assert got[k].dtype == ref[k].dtype, k
        np.testing.assert_array_equal(got[k], ref[k][:n_obj], err_msg=k)


# the issue asks >= 0.88, 0.94, 0.85 (an independent implementation: 0.889, 0.948, 0.866);
# this one measured 0.889, 0.981, 0.915: the floors guard that
FLOORS = {"gnss": 0.88, "gnss-consensus": 0.97, "geometric-nognss": 0.90}


@pytest.mark.parametrize("name", list(FLOORS))
def test_learning_free_f1_on_dev_runs(name):
    data = load(need_cad())
    summary = evaluate(get_matcher(name), data.select("084-087"), data.select("069-083"),
                       n_boot=0, show=False).summary
    assert summary["f1"] >= FLOORS[name], summary
    assert summary["n_pairs"] == 1642
