"""Multiply-accumulate counting through forward hooks, so the cost figures in the model docstrings come from the
modules that actually run rather than from hand arithmetic."""
from __future__ import annotations

import torch
from torch import nn


def _conv_macs(module: nn.Module, inputs: tuple[torch.Tensor, ...], output: torch.Tensor) -> int:
    kernel = module.weight.shape[2] * module.weight.shape[3]
    if isinstance(module, nn.ConvTranspose2d):  # each input element scatters into out_channels/groups × kernel
        return inputs[0].numel() * (module.out_channels // module.groups) * kernel
    return output.numel() * (module.in_channels // module.groups) * kernel


def _linear_macs(module: nn.Module, inputs: tuple[torch.Tensor, ...], output: torch.Tensor) -> int:
    return output.numel() * module.in_features


_COUNTERS = {nn.Conv2d: _conv_macs, nn.ConvTranspose2d: _conv_macs, nn.Linear: _linear_macs}


def count_macs(model: nn.Module, example: torch.Tensor) -> int:
    """MACs of one forward pass of `model` on `example` (convolutions, transposed convolutions and linear layers;
    activations, pooling and additions are not counted, as is customary)."""
    total = 0

    def hook(module, inputs, output):
        nonlocal total
        total += _COUNTERS[type(module)](module, inputs, output)

    handles = [m.register_forward_hook(hook) for m in model.modules() if type(m) in _COUNTERS]
    try:
        with torch.inference_mode():
            model(example)
    finally:
        for h in handles:
            h.remove()
    return total


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
