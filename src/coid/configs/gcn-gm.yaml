# GCN-GM as shipped (coid train src/coid/configs/gcn-gm.yaml --export models/coid_models/gcn-gm.pt).
# SplineCNN (Fey et al. 2018) over the Delaunay graph, S = H H'ᵀ, SoftMax, Hungarian; no GNSS.
arch: gcn-gm
data: ../../../../shared/data/cad/cad-val.npz  # relative to this file
train_runs: "069-083"
dev_runs: "084-087"   # reported, never used to select anything
epochs: 50
batch_size: 64
lr: 1.0e-3
loss: nll             # -log Y_ij of the true pairs
seed: 0
out: runs/gcn-gm
threads: 1
dev_every: 5
model:
  hidden: 64          # small: the first layer alone is 25 kernels x 900 x 64
  layers: 2
  kernel_size: 5      # SplineCNN's default, 5 x 5 kernels over u in [0, 1]^2
  dropout: 0.5
  plane: bev
  edge_attr: cartesian
  tau: 0.0            # confidence threshold; the shipped value is refit on the training runs
