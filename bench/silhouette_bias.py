"""Where the silhouette likelihood puts an object that sits still at its true pose (tracker/silhouette.py).

    python bench/silhouette_bias.py SET... [--trials 4]

For every 20th frame of the first trials of each set, slides the true pose along the horizontal direction
away from the camera (−10 … +10 mm in 1 mm steps) and reports where the IoU with the frame's segmentation
is best, for the plain cv2 fill, the fill eroded once (the tracker's), and eroded twice. A positive bias
means the likelihood prefers the object farther from the camera than it is. Ground truth is read here;
the tracker never sees it.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

SHIFTS = np.linspace(-0.010, 0.010, 21)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="+")
    parser.add_argument("--trials", type=int, default=4)
    args = parser.parse_args()
    from predictors.formats.trial import load_trial, trial_dirs
    from tracker.observation.likelihood import SilhouetteLikelihood
    from tracker.observation.segmentation import OccluderRenderer, Segmenter
    from tracker.observation.silhouette import SilhouetteRenderer
    from predictors.formats.video import read_video

    fills = {"plain": 0, "eroded once": 1, "eroded twice": 2}

    print(f"{'set':<20} {'fill':<14} {'bias (mm)':>10} {'sd (mm)':>8} {'IoU at truth':>13}")
    for s in args.sets:
        results = {name: [] for name in fills}
        for path in trial_dirs(s)[: args.trials]:
            trial = load_trial(path)
            frames = read_video(trial.video, n_frames=len(trial.t), width=trial.camera.width,
                                height=trial.camera.height)
            occluders = OccluderRenderer(trial.camera, trial.finger, base_xyz=trial.meta["arm"]["base_xyz"])
            segmenter = Segmenter(trial.camera, np.asarray(trial.meta["object"]["color"]), occluders=occluders)
            likelihoods = {name: SilhouetteLikelihood(SilhouetteRenderer(trial.mesh, trial.camera, erosions=k))
                           for name, k in fills.items()}
            truth = trial.ground_truth()
            p_world_camera = np.asarray(trial.camera.T_world_camera)[:3, 3]
            for k in range(5, len(frames), 20):
                observation = segmenter.observe(frames[k], trial.T_world_finger[k], trial.joints[k])
                away = truth[k, :3, 3] - p_world_camera
                away[2] = 0.0
                away /= np.linalg.norm(away)
                T = np.repeat(truth[k][None], len(SHIFTS), axis=0)
                T[:, :3, 3] += SHIFTS[:, None] * away
                for name, likelihood in likelihoods.items():
                    iou = likelihood.iou(T, observation)
                    results[name].append((SHIFTS[int(np.argmax(iou))] * 1000, iou[len(SHIFTS) // 2]))
        for name, r in results.items():
            bias, at_truth = np.array(r).T
            print(f"{s.rstrip('/').split('/')[-1]:<20} {name:<14} {bias.mean():>+10.1f} {bias.std():>8.1f}"
                  f" {at_truth.mean():>13.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
