"""Fit the grasp-stability model (``grasp.stability``) on execution labels and say how well it ranks.

Reads the ``labels/`` of simgrasp runs made with ``--label-candidates K``, fits the logistic regression
on all of them, and reports, by leave-scenes-out cross-validation (``--folds`` groups of whole scenes),
the ROC AUC of P(lifted) against that of the predictor's score alone, and the success rate of the
candidate each would pick per labelled attempt (the best of the labelled free candidates by each ranking,
against the first in score order). Writes the model JSON (for ``simgrasp --stability-model``) and a
report JSON beside it.

Example::

    edgegrasp simgrasp --dataset DATA --split train --max-scenes 40 --label-candidates 8 \\
        --max-approach-deg 20 --collision-clearance 0.005 --occlusion-depth 0.01 --out runs/labels_train
    python scripts/fit_stability.py runs/labels_train --out runs/stability.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from edgegrasp.grasp.stability import STABILITY_FEATURES, STABILITY_L2, fit_stability
from edgegrasp.sim.execution_labels import LABELS_DIR
from edgegrasp.utils.atomic import write_text_atomic

FOLDS = 5
"""Cross-validation folds of whole scenes."""


def auc(score: np.ndarray, positive: np.ndarray) -> float:
    """ROC AUC (the Mann-Whitney statistic; ties count half); NaN with one class only."""
    from scipy.stats import rankdata

    positive = np.asarray(positive, bool)
    n1, n0 = positive.sum(), (~positive).sum()
    if n1 == 0 or n0 == 0:
        return float("nan")
    ranks = rankdata(score)
    return float((ranks[positive].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def load(folders: list[Path]) -> dict:
    """Every labelled candidate: features, lifted, and its (folder, scene, attempt) group."""
    xs, ys, scene, attempt = [], [], [], []
    for f_index, folder in enumerate(folders):
        files = sorted((folder / LABELS_DIR).glob("scene_*.npz"))
        if not files:
            raise SystemExit(f"{folder}: no {LABELS_DIR}/scene_*.npz (simgrasp --label-candidates K)")
        for path in files:
            with np.load(path) as d:
                if tuple(d["feature_names"]) != STABILITY_FEATURES:
                    raise SystemExit(f"{path}: other features than this version's; relabel")
                xs.append(d["features"])
                ys.append(d["reasons"] == "success")
                scene += [f"{f_index}:{path.stem}"] * len(d["reasons"])
                attempt += list(d["attempt"])
    return {"x": np.concatenate(xs), "y": np.concatenate(ys), "scene": np.array(scene),
            "attempt": np.array(attempt)}


def picked_success(groups: np.ndarray, ranking: np.ndarray, y: np.ndarray) -> float:
    """Mean over groups (labelled attempts) of the lifted flag of the candidate ranked first."""
    wins = []
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        wins.append(y[idx[np.argmax(ranking[idx])]])
    return float(np.mean(wins))


def cross_validate(data: dict, folds: int, l2: float) -> dict:
    """Out-of-fold P(lifted) for every candidate (whole scenes held out) and what it ranks."""
    scenes = np.unique(data["scene"])
    rng = np.random.default_rng(0)
    fold_of = dict(zip(rng.permutation(scenes), np.arange(len(scenes)) % folds))
    fold = np.array([fold_of[s] for s in data["scene"]])
    p = np.zeros(len(data["y"]))
    for k in range(folds):
        held = fold == k
        model = fit_stability(data["x"][~held], data["y"][~held], l2)
        p[held] = model.probability(data["x"][held])
    x, y = data["x"], data["y"]
    groups = np.char.add(np.char.add(data["scene"], "#"), data["attempt"].astype(str))
    position = x[:, STABILITY_FEATURES.index("candidate_position")]
    score = x[:, STABILITY_FEATURES.index("score")]
    return {
        "auc_stability": auc(p, y),
        "auc_score": auc(score, y),
        "picked_success_first_free": picked_success(groups, -position, y),
        "picked_success_stability": picked_success(groups, p, y),
        "any_labelled_lifted": float(np.mean([y[groups == g].any() for g in np.unique(groups)])),
        "attempts": int(len(np.unique(groups))),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path, help="simgrasp output folders with labels/")
    ap.add_argument("--out", required=True, type=Path, help="the model JSON to write")
    ap.add_argument("--folds", type=int, default=FOLDS, help=f"cross-validation folds of scenes ({FOLDS})")
    ap.add_argument("--l2", type=float, default=STABILITY_L2, help=f"L2 penalty ({STABILITY_L2})")
    args = ap.parse_args(argv)
    data = load(args.folders)
    y = data["y"]
    print(f"{len(y)} labelled candidates in {len(np.unique(data['scene']))} scenes, {y.mean():.1%} lifted")
    cv = cross_validate(data, args.folds, args.l2)
    folders = [str(f.resolve()) for f in args.folders]
    model = fit_stability(data["x"], y, args.l2, trained_on={"folders": folders})
    model.save(args.out)
    report = {"labels": int(len(y)), "lifted": int(y.sum()), "cross_validation": cv, "l2": args.l2,
              "weights": dict(zip(STABILITY_FEATURES, model.weights))}
    write_text_atomic(args.out.with_suffix(".report.json"), json.dumps(report, indent=1))
    print(json.dumps(cv, indent=1))
    for name, w in sorted(report["weights"].items(), key=lambda kv: -abs(kv[1])):
        print(f"  {name:28s} {w:+.3f}")
    print(f"model: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
