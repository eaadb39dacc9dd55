"""Record what `slam run` feeds the SLAM (each frame's stamp, features, depth, image, and the Slam's settings), then
replay it through the Slam of the code in the current directory: the denoiser runs once, and a replay is serial, so
code versions compare on the same inputs (docs/tracker-speed.md "Fewer RGB-D keyframes").

python -m bench.slam_replay record OUT.pkl -- SLAM-RUN-ARGS (e.g. BAG --frontend clear-ir-fast --mode rgbd --serial)
python -m bench.slam_replay replay OUT.pkl GROUNDTRUTH.tum [--max-frames N] [--set FIELD=VALUE ...]

A replay prints the frames, keyframes made, kept and culled, map points, loops, ATE (se3) and its share of the path,
frames posed by depth, and frames lost. The pickle holds the run's own objects: replay it only with code whose
classes it was recorded with (or a later version of them: a field added to SlamConfig since takes its default)."""
import argparse
import dataclasses
import pickle
import sys

import slam.system
from bench.slam_config_run import overrides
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


def replay(path: str, ground_truth: str, max_frames: int | None = None, settings: tuple[str, ...] = ()) -> int:
    with open(path, "rb") as f:
        r = pickle.load(f)
    config = dataclasses.replace(r["config"], **overrides(list(settings)))
    s = slam.system.Slam(r["camera"], r["mode"], config, r["matcher"], r["vocabulary"],
                         frame_matcher=r["frame_matcher"])
    frames = r["frames"][:max_frames]
    n_kf = sum(s.process(t, features, depth, image).is_keyframe for t, features, depth, image in frames)
    s.finish()
    result = ate(read_tum(ground_truth), s.trajectory(), "se3")
    share = 100 * result.stats.rmse / path_length(result.gt)
    st = s.stats
    print(f"{len(frames)} frames, {n_kf} keyframes made ({st.n_keyframes} kept, {st.n_keyframes_culled} culled), "
          f"{st.n_map_points} map points, loops {st.n_loops_accepted} accepted / {st.n_loops_rejected} refused, "
          f"ATE {result.stats.rmse:.4f} m ({share:.2f} % of path), posed by depth {st.n_depth_posed}, lost {st.n_lost}")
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
    rep.add_argument("--max-frames", type=int, default=None, help="replay only the first N frames")
    rep.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="SlamConfig fields to override")
    args = p.parse_args()
    if args.verb == "record":
        return record(args.out, [a for a in args.run_args if a != "--"])
    return replay(args.recording, args.ground_truth, args.max_frames, tuple(args.set))


if __name__ == "__main__":
    sys.exit(main())
