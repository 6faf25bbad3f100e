"""Run graspnetAPI's own ``GraspNet.loadGrasp(format='6d')`` and save its arrays (oracle side, not edgegrasp).

Runs in the graspnetAPI environment (``EDGEGRASP_ORACLE_PYTHON``), never imported by edgegrasp itself.

usage: python oracle_load_grasp.py --root ROOT --scene 0 --anns 0,1 [--camera realsense] [--thresh 0.4]
       --out X.npz
       [--images]
Writes ``ann_NNNN`` = (N, 17) float32 GraspGroup arrays; with ``--images`` also graspnetAPI's ``loadRGB``,
``loadDepth``, ``loadMask`` and ``loadScenePointCloud(format='numpy')`` results as ``rgb_NNNN``,
``depth_NNNN``, ``label_NNNN``, ``cloud_NNNN``.
"""

import argparse
import os

import numpy as np

# graspnetAPI's vendored dex-net still uses np.int / np.float / np.bool (removed in numpy 1.24)
for _name, _type in (("int", int), ("float", float), ("bool", bool)):
    if not hasattr(np, _name):
        setattr(np, _name, _type)

from graspnetAPI import GraspNet  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", required=True)
    ap.add_argument("--scene", type=int, required=True)
    ap.add_argument("--anns", required=True)
    ap.add_argument("--camera", default="realsense")
    ap.add_argument("--thresh", type=float, default=0.4)
    ap.add_argument("--out", required=True)
    ap.add_argument("--images", action="store_true")
    a = ap.parse_args()
    # split='custom' instead of 'all': 'all' opens object_id_list.txt of all 190 scenes
    api = GraspNet(a.root, a.camera, split="custom", sceneIds=[a.scene])
    list_path = os.path.join(a.root, "scenes", f"scene_{a.scene:04d}", "object_id_list.txt")
    with open(list_path) as f:
        obj_ids = [int(x) for x in f.read().split()]
    grasp_labels = api.loadGraspLabels(obj_ids)
    collision_labels = api.loadCollisionLabels(a.scene)
    out = {}
    for ann in (int(x) for x in a.anns.split(",")):
        group = api.loadGrasp(a.scene, ann, format="6d", camera=a.camera, grasp_labels=grasp_labels,
                              collision_labels=collision_labels, fric_coef_thresh=a.thresh)
        out[f"ann_{ann:04d}"] = np.asarray(group.grasp_group_array, dtype=np.float32)
        if a.images:
            out[f"rgb_{ann:04d}"] = api.loadRGB(a.scene, a.camera, ann)
            out[f"depth_{ann:04d}"] = api.loadDepth(a.scene, a.camera, ann)
            out[f"label_{ann:04d}"] = api.loadMask(a.scene, a.camera, ann)
            cloud, _ = api.loadScenePointCloud(a.scene, a.camera, ann, format="numpy")
            out[f"cloud_{ann:04d}"] = cloud
    np.savez(a.out, **out)


if __name__ == "__main__":
    main()
