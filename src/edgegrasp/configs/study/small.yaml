# The comparison this project runs on a 2-core CPU (docs/study.md): the four key rows of Tables I-II
# at the small size, two seeds, the same budget for every run. Give the dataset with --dataset.
size: small
variants: [gsnet, gsnet_rgb, edgegrasp_no_esea, edgegrasp]
seeds: [0, 1]
splits: [test_seen, test_similar, test_novel]
budget:
  epochs: 2
  steps_per_epoch: 300
  max_train_frames: 0
  overrides: []
eval:
  edge_only: true
  edge_px: 10
  threads: 1
  predictor:                 # the dump's PredictorConfig; unnamed keys stay the study's (no top-k, argmax decode)
    collision_thresh: 0.01
