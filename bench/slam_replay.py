"""Record what `slam run` feeds the SLAM (each frame's stamp, features, depth, image, and the Slam's settings), then
replay it through the Slam of the code in the current directory: the denoiser runs once, and a replay is serial, so
code versions compare on the same inputs (docs/tracker-speed.md "Fewer RGB-D keyframes").

python -m bench.slam_replay record OUT.pkl -- SLAM-RUN-ARGS (e.g. BAG --frontend clear-ir-fast --mode rgbd --serial)
python -m bench.slam_replay replay OUT.pkl GROUNDTRUTH.tum

A replay prints the frames, keyframes made, ATE (se3) and its share of the path, frames posed by depth, and frames
lost. The pickle holds the run's own objects: replay it only with code whose classes it was recorded with."""
import argparse
import pickle
import sys

import slam.system
from datasets.atomic import atomic_write_bytes
from datasets.trajectory import read_tum
from slam.evaluation import ate, path_length


def record(out: str, run_args: list[str]) -> int:
    from slam.cli import main as slam_main
    Slam = slam.system.Slam
    init, process = Slam.__init__, Slam.process
    recorded: dict = {"frames": []}

    def recording_init(self, camera, mode="mono", config=slam.system.SlamConfig(), matcher=None, vocabulary=None,
                       concurrent_mapping=False, frame_matcher=None):
        recorded.update(camera=camera, mode=mode, config=config, matcher=matcher, vocabulary=vocabulary,
                        frame_matcher=frame_matcher)
        init(self, camera, mode, config, matcher, vocabulary, concurrent_mapping, frame_matcher)

    def recording_process(self, t, features, depth=None, image=None):
        recorded["frames"].append((t, features, depth, image))
        return process(self, t, features, depth, image)

    Slam.__init__, Slam.process = recording_init, recording_process
    rc = slam_main(["run", *run_args])
    atomic_write_bytes(out, pickle.dumps(recorded))
    return rc


def replay(path: str, ground_truth: str) -> int:
    with open(path, "rb") as f:
        r = pickle.load(f)
    s = slam.system.Slam(r["camera"], r["mode"], r["config"], r["matcher"], r["vocabulary"],
                         frame_matcher=r["frame_matcher"])
    n_kf = sum(s.process(t, features, depth, image).is_keyframe for t, features, depth, image in r["frames"])
    s.finish()
    result = ate(read_tum(ground_truth), s.trajectory(), "se3")
    share = 100 * result.stats.rmse / path_length(result.gt)
    print(f"{len(r['frames'])} frames, {n_kf} keyframes, ATE {result.stats.rmse:.4f} m ({share:.2f} % of path), "
          f"posed by depth {s.stats.n_depth_posed}, lost {s.stats.n_lost}")
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="verb", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("out")
    rec.add_argument("run_args", nargs=argparse.REMAINDER)
    rep = sub.add_parser("replay")
    rep.add_argument("recording")
    rep.add_argument("ground_truth")
    args = p.parse_args()
    if args.verb == "record":
        return record(args.out, [a for a in args.run_args if a != "--"])
    return replay(args.recording, args.ground_truth)


if __name__ == "__main__":
    sys.exit(main())
