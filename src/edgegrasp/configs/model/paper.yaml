# The paper's network (section IV, V.A.2): DINOv2 ViT-B/14 (frozen, facebook/dinov2-base), 25,000
# points, 256-channel F_ext / F_int, 8-head ESEA, GSNet heads. Its values are the defaults of
# edgegrasp.models.config (EdgeGraspConfig() is this preset): this file only names the size, so the
# numbers live in one place. Needs a GPU and the DINOv2 weights (hub name or a local directory written
# by save_pretrained: image.pretrained=/path/to/dir).
size: paper
