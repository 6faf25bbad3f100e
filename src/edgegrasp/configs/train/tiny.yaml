# Test-suite training: the tiny model, one frame per step, a few steps; no validation.
model_name: edgegrasp_tiny
labels:
  min_object_points: 5
  min_grasp_points: 16
augment:
  enabled: true
data:
  val_splits: []
  num_workers: 0
optim:
  lr: 0.001
  lr_decay: 0.95
  epochs: 2
  batch_size: 1
loop:
  log_every: 1
  val_every: 1
