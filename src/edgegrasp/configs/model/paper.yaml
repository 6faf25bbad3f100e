# The paper's network (section IV, V.A.2): DINOv2 ViT-B/14 (frozen), 25,000 points, 256-channel
# F_ext / F_int, GSNet heads. Needs a GPU and the facebook/dinov2-base weights (hub name or a local
# directory written by save_pretrained: image.pretrained=/path/to/dir).
size: paper
feature_channels: 256
input:
  num_points: 25000
  image_height: 720          # GraspNet-1Billion RealSense frames are 1280x720; 720 = 45 * 16
  image_width: 1280
image:
  pretrained: facebook/dinov2-base
  freeze: true
  hidden_size: 768
  num_layers: 12
  num_heads: 12
  mlp_ratio: 4
  patch_size: 14
  intermediate_layers: [4, 8, 12]
graspable:
  channels: 256
  num_blocks: 2
  interior_threshold: 0.98   # S1
  graspable_threshold: 0.1   # S2
external:
  f_channels: [192, 384, 768]
  strides: [4, 8, 16]
cnn:
  channels: [64, 128, 256]
  out_channels: 64
point:
  voxel_size: 0.005
  init_dim: 32
  planes: [32, 64, 128, 256, 192, 192, 192, 192]
  conv0_kernel: 5
  propagation_neighbors: 3
fusion:
  keys: window
  window_size: 3
  window_stride_px: 4.0
  num_heads: 8
  pe_num_frequencies: 10
  mlp_ratio: 2
heads:
  num_seeds: 1024
  crop_channels: [256, 256]
