"""`slam train-denoiser`: train clear-ir, unet (pairs from emitter-on IR1, depth and colour, or from the emitter on/off
mode's consecutive frames: docs/denoiser-pairs.md), clear-ir-fast (distilled from a teacher: --teacher), zero-dce
(colour frames) or llformer and cidnet (dark colour frames and their lit twins, --lit-twins) on recordings; scale out
with `torchrun --nproc_per_node N -m slam.cli train-denoiser ...`."""
from __future__ import annotations

import argparse
import os
import shlex
from pathlib import Path

import torch

from datasets.errors import InputError
from datasets.onoff_pairs import PAIR_INPUTS, PAIR_TARGETS
from datasets.training_inputs import TrainingInput, check_training_scene, resolve_input
from denoise.colour_models import COLOUR_PAIRED_MODELS
from denoise.loss import LOSS_TERMS, DenoiseLossConfig, parse_loss_weights
from denoise.perceptual import DEFAULT_EXTRACTOR, FEATURE_EXTRACTORS
from denoise.train import TrainConfig, train
from denoise.sim_targets import SIM_TARGETS
from denoise.train_model import PRIORS
from denoise.train_data import Sequence, split_by_sequence
from denoise.weights import MODELS
from slam.cli import option_words

VAL_FRACTION = 0.1


def configure(parser: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    parser.add_argument("inputs", nargs="+", metavar="RECORDING",
                        help="bags or simulator output folders, one sequence each")
    parser.add_argument("--val", nargs="+", default=None, metavar="RECORDING",
                        help="validation recordings (default: 10%% of the inputs, whole sequences)")
    parser.add_argument("--model", choices=list(MODELS), default=d.model)
    parser.add_argument("--out", default=d.out_dir, help="folder for weights, checkpoint, log and loss curve")
    parser.add_argument("--epochs", type=int, default=d.epochs)
    parser.add_argument("--batch-size", type=int, default=d.batch_size)
    parser.add_argument("--crop", type=int, default=d.crop, help="random crop size (multiple of 8)")
    parser.add_argument("--crops-per-frame", type=int, default=d.crops_per_frame)
    parser.add_argument("--every", type=int, default=d.every, help="use every n-th usable frame")
    parser.add_argument("--lr", type=float, default=d.lr)
    parser.add_argument("--patience", type=int, default=d.patience, help="early-stopping patience in epochs")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--device", default=d.device, help="cpu, cuda (one GPU per torchrun process)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads per process")
    parser.add_argument("--perceptual", choices=sorted(FEATURE_EXTRACTORS), default=DEFAULT_EXTRACTOR,
                        help="feature extractor of the perceptual loss")
    parser.add_argument("--perceptual-weights", default=None, metavar="FILE",
                        help="weights of the extractor (a torchvision vgg19 state dict for vgg19)")
    parser.add_argument("--loss-weights", default=None, metavar="TERM=W,...",
                        help=f"clear-ir/unet: weights of the loss terms ({', '.join(LOSS_TERMS)}; any subset, the "
                             "others keep their defaults), e.g. mae=0.15,ssim=0.85,perceptual=0.5")
    parser.add_argument("--exposure-mean", type=_exposure, default=d.exposure_mean, metavar="M",
                        help="clear-ir/unet: scale each input frame to mean intensity M in [0, 1] first, as at "
                             "inference ('off' for none)")
    parser.add_argument("--image-scale", type=float, default=d.image_scale, metavar="S",
                        help="area-resize every frame by S first, as `slam run` feeds the frontend (0.5 for "
                             "clear-ir and unet there)")
    parser.add_argument("--init-weights", default=None, metavar="FILE",
                        help="fine-tune: start from these weights of the same model (e.g. the shipped file) with a "
                             "fresh optimiser and learning-rate schedule")
    parser.add_argument("--temporal-weight", type=float, default=d.temporal_weight, metavar="W",
                        help="clear-ir/unet: weight of the temporal term (the output's error must move with the "
                             "scene between consecutive frames; needs ground-truth poses: a /ground_truth/pose topic "
                             "or groundtruth.tum beside each bag, as `slam sim` writes); 0: off")
    parser.add_argument("--input-frames", type=int, default=None, metavar="N",
                        help="clear-ir/unet: the network sees each frame with the N-1 before it (default: as many as "
                             "--init-weights takes, else 1); more than --init-weights takes starts the added ones at "
                             "zero weight")
    parser.add_argument("--prior", choices=PRIORS, default="none",
                        help="clear-ir: predict a residual on a reconstruction of the frame, so the untrained network "
                             "outputs it: classical (ir-classical's, from the frame alone) or fusion (ir-fusion's, "
                             "from the dots of the last frames moved by depth odometry; needs depth) "
                             "(candidates, docs/denoiser-dark.md); none: the paper's network")
    parser.add_argument("--sim-target", choices=SIM_TARGETS, default="colour",
                        help="clear-ir/unet on simulator output folders: the target is the colour frame warped into "
                             "IR1 (colour, the paper's), the scene under even NIR light (nir), or that image's "
                             "structure at the clean grey target's tone (nir-tone) (candidates, docs/denoiser-dark.md)")
    parser.add_argument("--pair-target", choices=PAIR_TARGETS, default=None,
                        help="clear-ir/unet, recordings in the emitter on/off mode: the target is the emitter-off "
                             "frames beside each emitter-on one (off) or its colour frame warped into IR1 (color); "
                             "default: off there, colour elsewhere")
    parser.add_argument("--pair-input", choices=PAIR_INPUTS, default=None,
                        help="clear-ir/unet, recordings in the emitter on/off mode: the input is on − off re-exposed "
                             "with sensor noise, as in the dark (dark), the emitter-on frame (lit), or a pair of "
                             "each (both); default: both there, the emitter-on frame elsewhere")
    parser.add_argument("--teacher", default=None, metavar="FILE",
                        help="distil: the targets are these weights' outputs on the input frames (e.g. "
                             "denoise/weights/clear-ir.pt for --model clear-ir-fast), computed once and cached in "
                             "--out, valid at every pixel")
    parser.add_argument("--lit-twins", type=Path, default=None, metavar="DIR",
                        help="llformer/cidnet: the folder holding each recording's lit twin under the recording's name "
                             "(the same path with the room lights on, whose colour is the target; "
                             "recipes/colour_pairs_data.sh)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--stop-after", type=int, default=None, metavar="EPOCHS",
                        help="end this invocation after EPOCHS epochs in all, writing the best weights and their record; "
                             "the learning-rate schedule still spans --epochs, and --resume continues later")
    parser.add_argument("--stop-after-minutes", type=float, default=None, metavar="M",
                        help="as --stop-after, before an epoch that would end more than M minutes after this "
                             "invocation began (judged by its slowest epoch so far; data loading counts)")


def _exposure(text: str) -> float | None:
    if text == "off":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a mean in (0, 1) or 'off', got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a mean in (0, 1) or 'off', got {text!r}")
    return value


def _frames(path: Path):
    from datasets.bag_reader import open_recording  # the reader room; imported when there is a bag to read

    with open_recording(path) as recording:
        yield from recording.frames()


def _lit_twin(item: TrainingInput, folder: Path | None):
    """The frames of `item`'s lit twin in `folder` (same name, same scene, path and seed), or None without one."""
    if folder is None:
        return None
    twin = resolve_input(folder / item.name)
    same = ("scene", "seq", "seed")
    if item.meta and twin.meta and any(item.meta.get(k) != twin.meta.get(k) for k in same):
        raise InputError(f"{twin.recording}: --lit-twins: not the same scene, path and seed as {item.recording}")
    return lambda: _frames(twin.recording)


def _sequence(item: TrainingInput, lit_twins: Path | None = None) -> Sequence:
    from datasets.bag_reader import open_recording  # the reader room; imported when there is a bag to read

    recording = open_recording(item.recording)

    def frames():
        try:
            yield from recording.frames()
        finally:
            recording.close()

    def ground_truth():
        with open_recording(item.recording) as again:
            return again.ground_truth

    truth = item.recording.parent / "truth" if item.meta is not None else None
    return Sequence(item.name, recording.rig, frames, ground_truth, str(item.recording), _lit_twin(item, lit_twins),
                    truth)


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this run, every option spelled out (under torchrun, the torchrun line)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    words = (["torchrun", f"--nproc_per_node={os.environ.get('LOCAL_WORLD_SIZE', world)}", "-m", "slam.cli"]
             if world > 1 else ["slam"])
    words += ["train-denoiser", *args.inputs, *option_words(args, skip=("inputs",))]
    if args.exposure_mean is None:
        words += ["--exposure-mean", "off"]  # None is not the default here: spell it out
    return shlex.join(words)


def training_config(args: argparse.Namespace) -> TrainConfig:
    """The TrainConfig of a parsed `slam train-denoiser` command line (the split is the caller's)."""
    weights = parse_loss_weights(args.loss_weights) if args.loss_weights is not None else {}
    return TrainConfig(
        model=args.model, out_dir=args.out, epochs=args.epochs, batch_size=args.batch_size, crop=args.crop,
        crops_per_frame=args.crops_per_frame, every=args.every, lr=args.lr, patience=args.patience, seed=args.seed,
        device=args.device, resume=args.resume, init_weights=args.init_weights, exposure_mean=args.exposure_mean,
        image_scale=args.image_scale, stop_after=args.stop_after,
        stop_after_minutes=args.stop_after_minutes, temporal_weight=args.temporal_weight,
        input_frames=args.input_frames, prior=args.prior, sim_target=args.sim_target,
        pair_target=args.pair_target, pair_input=args.pair_input, teacher=args.teacher,
        loss=DenoiseLossConfig(**weights, perceptual_extractor=args.perceptual,
                               perceptual_weights=args.perceptual_weights),
    )


def run(args: argparse.Namespace) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    config = training_config(args)  # bad --loss-weights fail before any recording is read
    if (args.lit_twins is not None) != (args.model in COLOUR_PAIRED_MODELS):
        raise InputError(f"--lit-twins: {' and '.join(COLOUR_PAIRED_MODELS)} need it (their targets), {args.model} "
                         "takes none" if args.lit_twins else f"--model {args.model}: needs --lit-twins DIR")
    items = [resolve_input(Path(p)) for p in [*args.inputs, *(args.val or [])]]
    for item in items:
        check_training_scene(item)
    if args.perceptual_weights is not None and not Path(args.perceptual_weights).is_file():
        raise InputError(f"{args.perceptual_weights}: --perceptual-weights file not found")
    sequences: dict[str, Sequence] = {}
    for item in items:
        if item.name in sequences:
            raise InputError(f"{item.recording}: another recording is also called {item.name!r}; rename one")
        sequences[item.name] = _sequence(item, args.lit_twins)
    names = list(sequences)
    if args.val:
        train_names, val_names = names[: len(args.inputs)], names[len(args.inputs):]
    else:
        train_names, val_names = split_by_sequence(names, VAL_FRACTION, args.seed)
    result = train(config, [sequences[n] for n in train_names], [sequences[n] for n in val_names], command_line(args))
    if result is not None:
        print(f"{result.weights} (sha256 {result.sha256}): best validation loss {result.best_val_loss:.4f} at "
              f"epoch {result.best_epoch} of {result.epochs_run}")
    return 0
