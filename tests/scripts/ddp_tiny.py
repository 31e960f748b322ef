"""Two-process training under torchrun (run by tests/test_ddp.py): ``ddp_tiny.py OUT_DIR``."""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from tiny_pairs import TINY_MODEL, tiny_pair  # noqa: E402

from coid.data.npz import from_pairs, save  # noqa: E402
from coid.train.loop import train  # noqa: E402

out = sys.argv[1]
path = os.path.join(out, "tiny.npz")
os.makedirs(out, exist_ok=True)
if os.environ.get("RANK", "0") == "0" and not os.path.exists(path):
    save(path, from_pairs([tiny_pair(s, run="001") for s in range(4)] + [tiny_pair(9, run="002")]))
while not os.path.exists(path):  # save() is atomic: the file appears complete
    time.sleep(0.1)
r = train({"data": path, "train_runs": "001", "dev_runs": "002", "epochs": 2, "batch_size": 4,
           "out": os.path.join(out, "run"), "threads": 1, "progress": False,
           "tensorboard": False, "model": TINY_MODEL})
if os.environ.get("RANK", "0") == "0":
    print("EPOCHS", len(r["history"]))
