"""Training data crosses into ``spawn`` / ``forkserver`` workers: the dataset objects pickle without their
cached values (edgegrasp.utils.caches)."""

from __future__ import annotations

import multiprocessing
import pickle

import numpy as np
from torch.utils.data import DataLoader


def test_graspnet_dataset_and_label_cache_pickle(box_dataset):
    from edgegrasp.data.graspnet import GraspNetDataset
    from edgegrasp.train.label_cache import LabelCache

    ds = GraspNetDataset(box_dataset)
    labels = ds.grasp_labels(0)
    copy = pickle.loads(pickle.dumps(ds))
    assert copy.root == ds.root and copy._grasp_labels.cache_info().currsize == 0
    assert np.array_equal(copy.grasp_labels(0).points, labels.points)
    cache = pickle.loads(pickle.dumps(LabelCache(ds, 0.4, max_objects=3, max_scenes=1)))
    assert cache.object_labels.cache_info().maxsize == 3 and cache.scene_labels.cache_info().maxsize == 1


def test_training_samples_load_in_a_spawned_worker(box_dataset):
    """A DataLoader worker started by ``spawn`` (the default from Python 3.14, and what a study's
    spawned stage gets) gets the same sample as the calling process."""
    from edgegrasp.train.config import load_train_config
    from edgegrasp.train.dataset import GraspNetTrainDataset
    from edgegrasp.train.samples import collate_samples

    cfg = load_train_config("tiny", ["augment.enabled=false"])
    ds = GraspNetTrainDataset(box_dataset, cfg, "train", augment=False)
    here = ds[0]
    loader = DataLoader(ds, batch_size=None, num_workers=1, collate_fn=None,
                        multiprocessing_context=multiprocessing.get_context("spawn"))
    there = next(iter(loader))
    assert np.array_equal(there.inputs.points, here.inputs.points)
    assert np.array_equal(there.graspness, here.graspness)
    assert collate_samples([there]) is not None
