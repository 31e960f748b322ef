# DGMC as shipped (coid train src/coid/configs/dgmc.yaml --export models/coid_models/dgmc.pt).
# Fey et al. 2020, dense variant: spline psi_1 -> S0, K consensus steps with psi_2 and phi; no GNSS.
arch: dgmc
data: ../../../../shared/data/cad/cad-val.npz  # relative to this file
train_runs: "069-083"
dev_runs: "084-087"   # reported, never used to select anything
epochs: 20            # an epoch costs 3x GCN-GM's (10 consensus steps): ~15 min on 1 thread
batch_size: 64
lr: 1.0e-3
loss: nll             # on both Y0 and the refined Y, as DGMC
seed: 0
out: runs/dgmc
threads: 1
dev_every: 5
model:
  hidden: 64
  layers: 2
  kernel_size: 5
  dropout: 0.5
  r: 32               # indicator width, DGMC's PascalVOC setting
  psi2_layers: 2
  steps: 10           # K
  plane: bev
  edge_attr: cartesian
  tau: 0.0
