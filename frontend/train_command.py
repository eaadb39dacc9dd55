"""`slam train-features`: train the SuperPoint-style network (synthetic shapes, then frames via homographic adaptation).

Stage `shapes` pre-trains the detector (MagicPoint) on rendered shapes. Stage `joint` pseudo-labels frames (training
recordings in several views, or a folder of grey images) by homographic adaptation with the --init detector, then
trains detector and descriptor on warped pairs. Stage `aliked-labels` labels the clean targets of simulator
recordings with ALIKED-t16 and trains on pairs of CLEAR-IR output and clean target (frontend.aliked_labels).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

from datasets.errors import InputError
from frontend.aliked_labels import CACHE_NAME, labelled_views, read_cache, write_cache
from frontend.superpoint import SuperPointNet, load_superpoint_state, resolve_device
from frontend.train import STAGES, LabelledImage, TrainConfig, file_sha256, pseudo_label, train
from frontend.training_frames import VIEWS, recording_frames

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm", ".bmp", ".tif", ".tiff")


def configure(parser: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    parser.add_argument("--stage", choices=STAGES, default="shapes",
                        help="shapes: detector on synthetic shapes; joint: detector + descriptor on --images; "
                             "aliked-labels: on ALIKED's detections on --recordings' clean targets")
    parser.add_argument("--out", type=Path, required=True, help="output folder (weights, JSON record, checkpoints)")
    parser.add_argument("--recordings", nargs="+", type=Path, metavar="RECORDING",
                        help="joint, aliked-labels: training bags or simulator output folders (reserved test "
                             "scenes refused)")
    parser.add_argument("--views", nargs="+", default=list(VIEWS), choices=VIEWS, metavar="VIEW",
                        help=f"joint stage: how --recordings frames are shown ({', '.join(VIEWS)}; clean: simulator "
                             "truth only) (default: all)")
    parser.add_argument("--every", type=int, default=10, help="joint, aliked-labels: every n-th frame of --recordings")
    parser.add_argument("--scale", type=float, default=0.5,
                        help="joint, aliked-labels: resize --recordings frames by this factor before labelling")
    parser.add_argument("--images", type=Path, help="joint stage: a folder of grey frames instead of --recordings")
    parser.add_argument("--init", type=Path,
                        help="starting weights (joint: the shapes-stage detector, required; aliked-labels: optional)")
    parser.add_argument("--steps", type=int, default=d.steps)
    parser.add_argument("--batch-size", type=int, default=d.batch_size)
    parser.add_argument("--height", type=int, default=d.height, help="training crop height (multiple of 8)")
    parser.add_argument("--width", type=int, default=d.width, help="training crop width (multiple of 8)")
    parser.add_argument("--lr", type=float, default=d.lr)
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    parser.add_argument("--descriptor-weight", type=float, default=d.descriptor_weight)
    parser.add_argument("--homographies", type=int, default=100, help="warps per frame in homographic adaptation")
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    parser.add_argument("--device", default="cpu", help="torch device for training and homographic adaptation")
    parser.add_argument("--resume", action="store_true", help="continue from the stage's checkpoint in --out")
    parser.add_argument("--tiny", action="store_true", help="smoke-test configuration: 3 steps on 64×64 crops")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def read_grey_images(folder: Path) -> tuple[list[str], list[np.ndarray]]:
    """All images in a folder, sorted by name, as grey uint8."""
    if not folder.is_dir():
        raise InputError(f"{folder}: --images folder not found")
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise InputError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)}) in the --images folder")
    images = []
    for p in paths:
        image = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise InputError(f"{p}: not a readable image")
        images.append(image)
    return [p.name for p in paths], images


def labelled_frames(args: argparse.Namespace, progress: bool) -> tuple[list[LabelledImage], dict]:
    """Pseudo-labels for the joint stage's frames, cached in --out/pseudo_labels.npz (reused when frames and detector
    match)."""
    if (args.images is None) == (args.recordings is None) or args.init is None:
        raise InputError("--stage joint needs --init (the shapes-stage detector) and one of --recordings or --images")
    if args.images is not None:
        names, images = read_grey_images(args.images)
    else:
        names, images = recording_frames(args.recordings, args.views, args.every, args.scale, progress)
    net = SuperPointNet()
    net.load_state_dict(load_superpoint_state(args.init))
    init_sha = file_sha256(args.init)
    net.to(resolve_device("--device", args.device))
    pixels = hashlib.sha256()
    for image in images:
        pixels.update(np.ascontiguousarray(image).tobytes())
    key = {"names": names, "frames_sha256": pixels.hexdigest(), "init_sha256": init_sha,
           "homographies": args.homographies, "seed": args.seed}
    cache = args.out / "pseudo_labels.npz"
    stored = read_cache(cache, key)
    if stored is not None:
        return [LabelledImage(im, stored[f"keypoints_{i}"]) for i, im in enumerate(images)], key
    labelled = list(pseudo_label(net, images, num_homographies=args.homographies, seed=args.seed, progress=progress))
    write_cache(cache, key, {f"keypoints_{i}": s.keypoints for i, s in enumerate(labelled)})
    return labelled, key


def run(args: argparse.Namespace) -> int:
    resolve_device("--device", args.device)
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    overrides = dict(stage=args.stage, seed=args.seed, descriptor_weight=args.descriptor_weight)
    if args.tiny:
        config = TrainConfig.tiny(**overrides)
    else:
        config = TrainConfig(steps=args.steps, batch_size=args.batch_size, height=args.height, width=args.width,
                             lr=args.lr, checkpoint_every=max(1, args.checkpoint_every), **overrides)
    progress = not args.no_progress
    labelled, extra = None, {}
    if config.stage == "joint":
        labelled, key = labelled_frames(args, progress)
        extra = {"pseudo_labels": {"frames": len(labelled), "homographies": key["homographies"]}}
    elif config.stage == "aliked-labels":
        if args.recordings is None or args.images is not None:
            raise InputError("--stage aliked-labels needs --recordings (simulator outputs with truth/clean), "
                             "not --images")
        labelled, key = labelled_views(args.recordings, args.every, args.scale, args.out / CACHE_NAME,
                                       progress=progress)
        extra = {"aliked_labels": {k: key[k] for k in ("aliked", "aliked_sha256", "frames", "keypoints_median")}}
    arguments = json.loads(json.dumps({k: v for k, v in vars(args).items() if not k.startswith("_")}, default=str))
    result = train(config, args.out, labelled=labelled, init=args.init, resume=args.resume,
                   command=shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]), progress=progress,
                   device=args.device, extra_metadata={"arguments": arguments, **extra})
    print(f"weights: {result.weights} (record: {result.metadata.name}, final loss {result.final_loss:.4f})")
    return 0
