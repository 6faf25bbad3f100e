"""Image-only pretraining of the image branch (the paper's frozen, pretrained encoder, made here).

* :mod:`.corpus` — many rendered views of settled synthetic scenes, as network images + object labels
  (``edgegrasp pretrain corpus``; sharded by scene, resumable);
* :mod:`.targets` — the 2-D targets the engine knows exactly: Ĝ's own label (the object masks) and the
  object boundaries;
* :mod:`.model` — the encoder with light dense heads (the full model's Graspable Head among them);
* :mod:`.loop` — the training loop (``edgegrasp pretrain train``) and its checkpoint, which a full
  model takes as ``image.pretrained`` (:mod:`edgegrasp.models.image_checkpoint`).
"""
