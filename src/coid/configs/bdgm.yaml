# BDGM as shipped (coid train src/coid/configs/bdgm.yaml --export models/coid_models/bdgm.pt).
# Re-implemented from the description of Gao et al. 2021: a spline GNN matcher with Monte-Carlo
# dropout, rows of high predictive uncertainty removed; no GNSS.
arch: bdgm
data: ../../../../shared/data/cad/cad-val.npz  # relative to this file
train_runs: "069-083"
dev_runs: "084-087"   # reported, never used to select anything
epochs: 50
batch_size: 64
lr: 1.0e-3
loss: nll
seed: 0
out: runs/bdgm
threads: 1
dev_every: 5
model:
  hidden: 64
  layers: 2
  kernel_size: 5
  dropout: 0.3        # MC dropout p
  samples: 20         # T at test time
  uncertainty: entropy
  plane: bev
  edge_attr: cartesian
  u_max: 1.0          # uncertainty bound; the shipped value is refit on the training runs
