# CPU training of the shipped checkpoint on a synthetic dataset (`edgegrasp synth DIR --preset small`):
# batch 1 (two shared cores), Adam 1e-3 x 0.95 per epoch as in the paper; one epoch is about an hour
# on 2 cores (docs/model.md), so this preset trains one epoch unless optim.epochs is raised.
model_name: edgegrasp_small
data:
  val_splits: [test_seen, test_similar, test_novel]
  num_workers: 1
optim:
  lr: 0.001
  lr_decay: 0.95
  epochs: 1
  batch_size: 1
  grad_clip_norm: 10.0
loop:
  log_every: 10
  val_every: 1
  checkpoint_every_steps: 200
