# Demonstration for issue 12's analysis: EdgeGrasp with the interior threshold S1 lowered from the
# paper's 0.98 to 0.5 (one value, chosen a priori as the midpoint; not tuned), same budget, seeds,
# dataset and evaluation as the `small` study.
size: small
variants: [edgegrasp]
seeds: [0, 1]
splits: [test_seen, test_similar, test_novel]
budget:
  epochs: 2
  steps_per_epoch: 300
  max_train_frames: 0
  overrides: [model.graspable.interior_threshold=0.5]
eval:
  edge_only: true
  edge_px: 10
  collision_thresh: 0.01
  threads: 1
  depth_preference: 1.0
