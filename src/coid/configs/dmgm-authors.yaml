# DMGM's network as the authors' code builds it (gaopeng5/DMGM, models/kernel_trans.py and
# models/loss_square.py): every difference from the shipped dmgm.yaml is a model key below.
# coid train src/coid/configs/dmgm-authors.yaml
data: ../../../../shared/data/cad/cad-val.npz
train_runs: "069-080"
calibrate_runs: "081-083"
dev_runs: "084-087"   # reported, never used to select anything
epochs: 60
batch_size: 64
lr: 1.0e-3
loss: mse
seed: 0
out: runs/dmgm-authors
threads: 2
dev_every: 20
model:
  hidden: 256
  heads: 4
  layers: 2
  dropout: 0.5          # once, before the final Linear
  attn_dropout: 0.5     # on the attention coefficients of every TransformerConv
  final_linear: true    # ReLU after every conv, then Linear 256->256 (Psi1), 128->128 (Psi2)
  r: 128
  psi2_layers: 2
  psi2_heads: 4
  psi2_dropout: 0.5
  steps: 10
  phi_dropout: 0.2
  phi_out_dropout: 0.2  # after phi's output layer too
  gnss: true
  gnss_eps: 0.1
  plane: xy             # the authors' Delaunay on camera x-y (pos[:, :2])
  edge_attr: dist_norm  # the authors' Distance(): 3-D distance over the graph's longest edge
  theta: 0.11
