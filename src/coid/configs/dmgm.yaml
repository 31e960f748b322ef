# DMGM as shipped (coid train src/coid/configs/dmgm.yaml --export models/coid_models/dmgm.pt).
# The paper's hyperparameters except where noted.
data: ../../../../shared/data/cad/cad-val.npz  # relative to this file
train_runs: "069-080"
# θ is fit on training runs the network never saw: fit on its own training runs it discards most
# dev matches (the network is over-confident there), see src/coid/checkpoints/dmgm.md
calibrate_runs: "081-083"
dev_runs: "084-087"   # reported, never used to select anything
epochs: 60
batch_size: 64        # the paper's 500 would give 4 updates an epoch on our 1.8k training pairs
lr: 1.0e-3
loss: mse             # Eq. 11; "nll" for DGMC's loss
seed: 0
out: runs/dmgm
threads: 2
dev_every: 20
model:
  hidden: 256
  heads: 4
  layers: 2
  dropout: 0.5
  r: 128
  steps: 10           # K
  phi_dropout: 0.2
  gnss: true
  gnss_eps: 0.1
  plane: bev
  # the paper's A_ij = |v_i - v_j|^2 reaches ~3400 m^2 here and makes S ~ 1e8 at initialisation;
  # the distance over the graph's longest edge keeps the attention trainable
  edge_attr: dist_norm
  theta: 0.11         # the authors' code; the shipped value is refit on calibrate_runs
