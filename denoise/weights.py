"""Weights files of the learned denoisers: which model, its architecture config and its state dict in one torch file,
so a file alone rebuilds the network it was trained as. Missing, corrupt or mismatched files are user errors."""
from __future__ import annotations

import dataclasses
import hashlib
import io
from pathlib import Path

import torch
from torch import nn

from datasets.atomic import atomic_write_bytes
from datasets.errors import InputError
from denoise.cidnet import CIDNet, CIDNetConfig
from denoise.clear_ir import ClearIR, ClearIRConfig, ClearIRFastConfig, ClearIRFusionConfig
from denoise.llformer import LLFormer, LLFormerConfig
from denoise.unet import UNet, UNetConfig
from denoise.zero_dce import DCENet, DCENetConfig

FORMAT = "clear-ir-slam/denoiser-weights/1"
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"

# model name -> (network class, its architecture config class)
MODELS: dict[str, tuple[type[nn.Module], type]] = {
    "clear-ir": (ClearIR, ClearIRConfig),
    "clear-ir-fusion": (ClearIR, ClearIRFusionConfig),  # a residual on ir-fusion's image (fused_input), NIR target
    "clear-ir-fast": (ClearIR, ClearIRFastConfig),
    "unet": (UNet, UNetConfig),
    "zero-dce": (DCENet, DCENetConfig),
    "llformer": (LLFormer, LLFormerConfig),
    "cidnet": (CIDNet, CIDNetConfig),
}


# a name whose files may hold weights saved under another model name of the same architecture: clear-ir-fusion is
# trained as `slam train-denoiser --model clear-ir --prior fusion`, and its shipped file keeps the bytes training wrote
SAVED_AS = {"clear-ir-fusion": ("clear-ir-fusion", "clear-ir")}


def default_weights_path(name: str) -> Path:
    """Where shipped weights of model `name` live (inside the package)."""
    return WEIGHTS_DIR / f"{name}.pt"


def build_model(name: str, config: dict | None = None) -> nn.Module:
    """A freshly initialised network of model `name`, with its default architecture unless `config` overrides it."""
    net_class, config_class = MODELS[name]
    fields = {f.name for f in dataclasses.fields(config_class)}
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in (config or {}).items()}
    if not set(values) <= fields:
        raise InputError(f"{name}: unknown architecture options {sorted(set(values) - fields)}")
    return net_class(config_class(**values))


def model_config(model: nn.Module) -> dict:
    return dataclasses.asdict(model.config)


def weights_bytes(name: str, model: nn.Module) -> bytes:
    """The serialised weights file of `model` (deterministic for equal weights: no timestamps inside)."""
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, "model": name, "config": model_config(model), "state_dict": state}, buffer)
    return buffer.getvalue()


def save_weights(path: str | Path, name: str, model: nn.Module) -> str:
    """Write a weights file atomically; returns its sha256."""
    data = weights_bytes(name, model)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def read_torch_file(path: str | Path, what: str, hint: str = "") -> object:
    """torch.load (tensors and plain containers only, on the CPU), or InputError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {what} not found{hint}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for truncated or foreign files
        raise InputError(f"{path}: not a readable {what} ({type(e).__name__})") from None


def load_weights(path: str | Path, name: str) -> nn.Module:
    """Rebuild model `name` from a weights file, or raise InputError naming the file."""
    path = Path(path)
    blob = read_torch_file(path, f"{name} weights file", f" (train one with `slam train-denoiser --model {name}`)")
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise InputError(f"{path}: not a {name} weights file written by `slam train-denoiser`")
    if blob.get("model") not in SAVED_AS.get(name, (name,)):
        raise InputError(f"{path}: holds {blob.get('model')} weights, not {name}")
    if name == "clear-ir-fusion" and not (blob.get("config") or {}).get("fused_input"):
        raise InputError(f"{path}: not a network on ir-fusion's image (train one with --prior fusion): use clear-ir")
    model = build_model(name, blob.get("config"))
    try:
        model.load_state_dict(blob["state_dict"])
    except (RuntimeError, KeyError, TypeError) as e:
        raise InputError(f"{path}: weights do not fit the {name} architecture ({str(e).splitlines()[0]})") from None
    return model


FIRST_CONVOLUTION = "context.encoder.0.0.weight"  # clear-ir and unet: the 3×3 convolution that sees the frames
HEAD_OUTPUT = ("head.2.weight", "head.2.bias")  # the refinement head's last convolution


def with_prior(model: nn.Module, pixel_scale: float, kind: str = "classical") -> nn.Module:
    """A clear-ir without a prior (the paper's network) rebuilt with one: `kind` "classical" computes it inside
    (ClearIRConfig.prior), "fusion" takes it as an added input channel (ClearIRConfig.fused_input). Its first
    convolution takes the prior at zero weight and its head's last convolution starts at zero, so it outputs the
    prior and fine-tuning keeps what the paper's network learnt in every other layer."""
    has = "classical" if model.config.prior else "fusion" if getattr(model.config, "fused_input", False) else None
    if has is not None:
        if has != kind:
            raise InputError(f"--prior {kind}: the starting weights already have a {has} prior")
        return model
    if model.config.input_frames > 1:
        raise InputError(f"a {kind} prior and --input-frames above 1 cannot be combined yet")
    config = (dataclasses.replace(model.config, prior=True, prior_scale=pixel_scale) if kind == "classical"
              else dataclasses.replace(model.config, fused_input=True))
    residual = type(model)(config)
    state = model.state_dict()
    kernel = state[FIRST_CONVOLUTION]
    grown = kernel.new_zeros(kernel.shape[0], kernel.shape[1] + 1, *kernel.shape[2:])
    grown[:, :-1] = kernel
    residual.load_state_dict({**state, FIRST_CONVOLUTION: grown,
                              **{key: torch.zeros_like(state[key]) for key in HEAD_OUTPUT}})
    return residual


def with_input_frames(model: nn.Module, frames: int) -> nn.Module:
    """`model` (a clear-ir or unet) rebuilt to take `frames` input frames, its first convolution's weights for the
    added (earlier) frames set to zero: it computes what `model` did, and fine-tuning learns to use the new input."""
    old = model.config.input_frames
    if frames > old and (getattr(model.config, "prior", False) or getattr(model.config, "fused_input", False)):
        raise InputError("a prior and --input-frames above 1 cannot be combined yet")
    if frames < old:
        raise InputError(f"--input-frames {frames}: the starting weights already take {old} frames")
    if frames == old:
        return model
    wider = type(model)(dataclasses.replace(model.config, input_frames=frames))
    state = model.state_dict()
    kernel = state[FIRST_CONVOLUTION]
    grown = kernel.new_zeros(kernel.shape[0], frames, *kernel.shape[2:])
    grown[:, :old] = kernel
    wider.load_state_dict({**state, FIRST_CONVOLUTION: grown})
    return wider
