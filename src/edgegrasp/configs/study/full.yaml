# Every row of the paper's Tables I-III (six variants) at the small size, two seeds.
size: small
variants: [gsnet, gsnet_rgb, gsnet_resnet, edgegrasp_no_strategy, edgegrasp_no_esea, edgegrasp]
seeds: [0, 1]
splits: [test_seen, test_similar, test_novel]
budget:
  epochs: 2
  steps_per_epoch: 300
eval:
  edge_only: true
  edge_px: 10
