"""`make_denoiser(name)`: every preprocessing method by the name the command line uses."""
from __future__ import annotations

from pathlib import Path

import torch

from datasets.errors import InputError
from denoise.base import Denoiser, Identity, TorchDenoiser
from denoise.classical import Clahe, IRClassical, Retinex
from denoise.colour_models import COLOUR_MODELS, LumaOutput
from denoise.fusion import DotFusion
from denoise.fusion_prior import FusionPriorDenoiser
from denoise.onnx_runtime import inference_model
from denoise.weights import MODELS, default_weights_path, load_weights

DENOISERS = ("clear-ir", "clear-ir-fusion", "clear-ir-fast", "unet", "clahe", "retinex", "ir-classical", "ir-fusion",
             "zero-dce", "llformer", "cidnet", "raw")
_CLASSICAL = {"clahe": Clahe, "retinex": Retinex, "ir-classical": IRClassical, "ir-fusion": DotFusion,
              "raw": Identity}


def make_denoiser(name: str, weights: str | Path | None = None, device: str = "cpu",
                  backend: str = "auto") -> Denoiser:
    """The denoiser called `name`. Learned ones load `weights` (default: the shipped file in denoise/weights/);
    a missing or corrupt file raises InputError naming it. They run on `backend` (denoise.onnx_runtime): "auto"
    is onnxruntime on the CPU where it is installed, else eager torch; build them after torch.set_num_threads."""
    if name in _CLASSICAL:
        if weights is not None:
            raise InputError(f"--weights: {name} is not a learned method and takes no weights")
        return _CLASSICAL[name]()
    if name not in MODELS:
        raise InputError(f"unknown denoiser {name!r}; choose from {', '.join(DENOISERS)}")
    try:
        torch.device(device)
    except RuntimeError:
        raise InputError(f"--device {device}: not a torch device (cpu, cuda, cuda:1, ...)") from None
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {device}: CUDA is not available on this machine")
    model = load_weights(weights if weights is not None else default_weights_path(name), name)
    if name in COLOUR_MODELS:
        return TorchDenoiser(name, inference_model(LumaOutput(model), name, 3, device, backend), device,
                             input_stream="color")
    frames = model.config.input_frames
    if getattr(model.config, "fused_input", False):
        return FusionPriorDenoiser(name, inference_model(model, name, frames + 1, device, backend),
                                   make_denoiser("clear-ir", device=device, backend=backend), device,
                                   exposure_mean=model.config.exposure_mean, exposure_clip=model.config.exposure_clip)
    return TorchDenoiser(name, inference_model(model, name, frames, device, backend), device,
                         exposure_mean=model.config.exposure_mean, input_frames=frames,
                         exposure_clip=model.config.exposure_clip)
