"""Why a monocular lap closes no loop: `slam run` with each loop-closure step logged, and the ground truth's
revisited keyframe ranked among the place-recognition scores (docs/denoiser-dark.md "Loops on the dark laps").

python -m bench.loop_diagnosis GT.tum [--forced] -- SLAM-RUN-ARGS (e.g. BAG --frontend clear-ir-fusion --mode mono)

For each keyframe that revisits an older one (the ground truth's nearest keyframe at least `loop_min_keyframe_gap`
older, within 0.5 m and 30°), prints that keyframe's rank among the database's scores and the detector's minimum
score; for every verification, the number each check saw (matches before and after the fixed-pattern filter,
PnP RANSAC and motion-only BA inliers, guided matches, the Sim(3) scale) and, for a verified loop, what the pose
graph (GNC) and the pairwise test (PCM) made of it. `--forced` also verifies the true revisited keyframe where the
detector did not propose it. The ground truth is read here only: the run itself never sees it.
"""
import argparse
import sys

import numpy as np

import slam.loop_closing as lc
import slam.matcher as sm
from datasets.trajectory import read_tum
from slam.cli import main as slam_main
from slam.geometry import rotation_angle

NEAR_M, NEAR_DEG = 0.5, 30.0


def true_revisit(gt, t_query: float, older_t: np.ndarray) -> tuple[int, float, float] | None:
    """Index into older_t of the ground truth's nearest older pose that looks the same way, its distance and angle."""
    def pose(t):
        return gt.poses[int(np.argmin(np.abs(gt.t - t)))]
    q = pose(t_query)
    best = None
    for i, t in enumerate(older_t):
        p = pose(t)
        d = float(np.linalg.norm(p[:3, 3] - q[:3, 3]))
        a = float(np.degrees(rotation_angle(p[:3, :3].T @ q[:3, :3])))
        if a <= NEAR_DEG and d <= NEAR_M and (best is None or d < best[1]):
            best = (i, d, a)
    return best


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("gt", help="ground-truth TUM file of the recording")
    p.add_argument("--forced", action="store_true", help="also verify the true revisited keyframe when not proposed")
    p.add_argument("run_args", nargs=argparse.REMAINDER)
    args = p.parse_args()
    gt = read_tum(args.gt)
    step: dict = {}
    match_frames = sm.DescriptorFrameMatcher.match_frames

    def logged_match_frames(self, query, train):
        pairs = match_frames(self, query, train)
        step["matches"] = len(pairs)
        return pairs

    pnp, refine, detect, verify, add_loop, group = (lc.pnp_ransac, lc.refine_pose, lc.LoopCloser.detect,
                                                    lc.LoopCloser.verify, lc.LoopCloser.add_loop,
                                                    lc.LoopCloser._consistent_group)

    def logged_pnp(K, X, uv, *a, **k):
        T, inl = pnp(K, X, uv, *a, **k)
        step["pnp"] = f"{len(X)} moved matches -> {0 if T is None else int(inl.sum())} PnP inliers"
        return T, inl

    def logged_refine(K, T, X, uv, *a, **k):
        T, inl = refine(K, T, X, uv, *a, **k)
        step.setdefault("refine", []).append(f"{len(X)} -> {int(inl.sum())}")
        return T, inl

    def logged_verify(self, kf, cand):
        step.clear()
        hyp = verify(self, kf, cand)
        c = self.config
        checks = f"  verify {kf.id} -> {cand.id}: " + "; ".join(
            [f"{step.get('matches', 0)} descriptor matches", step.get("pnp", f"< {c.loop_min_matches} moved")]
            + [f"BA {r}" for r in step.get("refine", [])])
        if hyp is None:
            print(checks + f" (need {c.loop_min_inliers // 2} after PnP/BA, {c.loop_min_inliers} guided): refused")
        else:
            print(checks + f"; verified with {len(hyp.match_points)} points, Sim(3) scale "
                  f"{np.cbrt(np.linalg.det(hyp.S_match_query[:3, :3])):.3f}")
        return hyp

    def logged_detect(self, kf):
        db, c = self.database, self.config
        query, seen = db.query, {}

        def spy(bow, exclude=None, min_score=0.0, top=None):
            seen["min_score"] = min_score
            return query(bow, exclude, min_score, top)

        db.query = spy
        try:
            confirmed = detect(self, kf)
        finally:
            db.query = query
        kfs = self.map.keyframes
        older = [k for k in kfs if k.id <= kf.id - c.loop_min_keyframe_gap]
        revisit = true_revisit(gt, kf.t, np.array([k.t for k in older])) if older else None
        if revisit is None:
            return confirmed
        true_kf = older[revisit[0]]
        ids, scores = query(db.vector(kf.id), exclude=np.arange(kf.id - c.loop_min_keyframe_gap + 1, kf.id + 1))
        rank = int(np.flatnonzero(ids == true_kf.id)[0]) + 1
        print(f"kf {kf.id} (t {kf.t - gt.t[0]:.1f} s): true revisit kf {true_kf.id} ({revisit[1]:.2f} m, "
              f"{revisit[2]:.0f}°), BoW rank {rank} of {len(ids)}, score {scores[rank - 1]:.3f} (best {scores[0]:.3f}, "
              f"detector's minimum {seen.get('min_score', float('nan')):.3f}); proposed {confirmed}")
        if args.forced and true_kf.id not in confirmed:
            print("  forced:", end="")
            logged_verify(self, kf, true_kf)
        return confirmed

    def logged_add_loop(self, match_kf, query_kf, S, n, external):
        loop = add_loop(self, match_kf, query_kf, S, n, external)
        print(f"  loop {query_kf} -> {match_kf}: {'accepted' if loop.accepted else 'refused by GNC and PCM'}")
        return loop

    def logged_group(self, loop, poses, unit):
        members = group(self, loop, poses, unit)
        print(f"  PCM: {len(members)} of {len(self._waiting) + 1} loops agree pairwise "
              f"(need {self.config.loop_group_size})")
        return members

    lc.pnp_ransac, lc.refine_pose = logged_pnp, logged_refine
    sm.DescriptorFrameMatcher.match_frames = logged_match_frames
    lc.LoopCloser.detect, lc.LoopCloser.verify = logged_detect, logged_verify
    lc.LoopCloser.add_loop, lc.LoopCloser._consistent_group = logged_add_loop, logged_group
    return slam_main(["run", *[a for a in args.run_args if a != "--"]])


if __name__ == "__main__":
    sys.exit(main())
