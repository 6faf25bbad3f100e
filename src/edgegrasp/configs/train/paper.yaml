# The paper's schedule (V.A.2): 15 epochs, batch 4, Adam 1e-3 x 0.95 per epoch, loss weights
# 10 / 100 / 15 / 10, frozen DINOv2 ViT-B/14 (GPU; torchrun for several GPUs).
model_name: edgegrasp_paper
data:
  val_splits: [test_seen, test_similar, test_novel]
  num_workers: 4
optim:
  lr: 0.001
  lr_decay: 0.95
  epochs: 15
  batch_size: 4
loop:
  amp: true
  log_every: 20
  val_every: 1
  checkpoint_every_steps: 1000
