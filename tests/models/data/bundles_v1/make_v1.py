"""Writes the version-1 bundles of this folder and what they predict. Run once with the source
of commit 751d9d2 (before the method registry, bundle version 1) first on the path:

    git worktree add /tmp/v1 751d9d2
    PYTHONPATH=/tmp/v1/src:tests python tests/models/data/bundles_v1/make_v1.py

`tests/models/test_methods_registry.py` loads them with today's code and checks the predictions.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from inline_robot import ARM, inline_robot
from unitac.models.synthetic import synthetic_frames
from unitac.models.train import TrainOptions, train

HERE = Path(__file__).resolve().parent


def main() -> None:
    arm = inline_robot(
        ARM,
        name="toy_arm",
        joints=("a1", "a2", "a3", "a4"),
        mj_joints=("j1", "j2", "j3", "j4"),
        home=(0.0, -0.5, 0.9, 0.0),
        links=("l1", "l2", "l3", "l4"),
    )
    pts = arm.sample_surface(4, rng=np.random.default_rng(3), links=("l2", "l3", "l4"))
    frames = synthetic_frames(arm, pts, n_configurations=3, frames_per_episode=20, seed=5)
    opts = TrainOptions(epochs=1, hidden=(16, 16), augment=0, seed=0)
    tare = np.asarray(frames.tau[~frames.contact].mean(axis=0))
    arrays: dict[str, np.ndarray] = {
        "q": frames.q,
        "tau": frames.tau,
        "tare": tare,
        "t": frames.t,
        "episode": np.asarray(frames.episode, dtype=np.int64),
    }
    for method in ("unitac", "paper-classification", "knn-regressor"):
        out = HERE / method
        if out.exists():
            shutil.rmtree(out)
        b = train(method, frames, options=opts)
        b.save(out)
        (out / ".unitac-output.json").unlink(missing_ok=True)
        pred = b.predict(frames.q, frames.tau, tare=tare, t=frames.t, episode=arrays["episode"])
        arrays[f"{method}.p_base"] = pred.p_base
        arrays[f"{method}.p_contact"] = pred.p_contact
        if pred.cls is not None:
            arrays[f"{method}.cls"] = pred.cls
        if pred.force is not None:
            arrays[f"{method}.force"] = pred.force
    np.savez(HERE / "expected.npz", **arrays)


if __name__ == "__main__":
    main()
