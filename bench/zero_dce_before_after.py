"""Before/after of the shipped Zero-DCE on held-out dark colour frames, and its zero-reference losses against an
untrained DCE-Net: the check that training brightened the frames without blowing them out.

Frames: one pose of each reserved test scene (never trained on) at LL and ELL, rendered as `slam eval-denoise` does.
Writes OUT/before_after.png (rows: scene × lighting; columns: colour input, enhanced colour, the grey image the
frontend gets) and OUT/stats.json (per lighting: mean grey level in and out, fraction of output pixels saturated,
and each zero-reference loss of the trained and of a freshly initialised network). Run:
    python -m bench.zero_dce_before_after [--weights FILE] [--out bench/results/zero-dce]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
import torch

from datasets.atomic import atomic_write_bytes, atomic_write_text
from datasets.sim.scenes import TEST_SCENES
from denoise.base import pad_to_multiple, to_grey
from denoise.eval_set import rendered_source
from denoise.weights import build_model, default_weights_path, load_weights
from denoise.zero_dce import DCENet, ZeroReferenceLoss

LIGHTS = ("ll", "ell")
TILE = (256, 192)
SATURATED = 250  # grey level counted as blown out


def enhance(net: DCENet, rgb: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
    """Enhanced RGB uint8 and the four zero-reference losses of `net` on one frame."""
    x, (h, w) = pad_to_multiple(torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0)
    with torch.inference_mode():
        y, curves = net(x)
        loss = ZeroReferenceLoss()
        parts = {"spatial": loss.spatial_consistency(x, y), "exposure": loss.exposure(y),
                 "colour": loss.colour_constancy(y), "smoothness": loss.illumination_smoothness(curves),
                 "total": loss(x, y, curves)}
    out = (y[0, :, :h, :w].clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()
    return out, {k: float(v) for k, v in parts.items()}


def tile(image: np.ndarray, label: str) -> np.ndarray:
    rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
    small = cv2.resize(rgb, TILE, interpolation=cv2.INTER_AREA)
    (w, h), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    cv2.rectangle(small, (0, 0), (w + 10, h + 12), (0, 0, 0), cv2.FILLED)
    cv2.putText(small, label, (5, h + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1, cv2.LINE_AA)
    return small


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, default=default_weights_path("zero-dce"))
    parser.add_argument("--out", type=Path, default=Path("bench/results/zero-dce"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    trained = load_weights(args.weights, "zero-dce").eval()
    torch.manual_seed(args.seed)
    untrained = build_model("zero-dce").eval()

    rows, stats = [], {light: {"frames": 0, "mean_in": 0.0, "mean_out": 0.0, "saturated_out": 0.0,
                               "saturated_in": 0.0, "trained": {}, "untrained": {}} for light in LIGHTS}
    for frame in rendered_source(list(TEST_SCENES), list(LIGHTS), 1, args.seed, 1.0).frames:
        out, parts = enhance(trained, frame.color)
        _, parts0 = enhance(untrained, frame.color)
        grey_in, grey_out = to_grey(frame.color), to_grey(out)
        s = stats[frame.light]
        s["frames"] += 1
        s["mean_in"] += float(grey_in.mean())
        s["mean_out"] += float(grey_out.mean())
        s["saturated_in"] += float((grey_in >= SATURATED).mean())
        s["saturated_out"] += float((grey_out >= SATURATED).mean())
        for key, value in parts.items():
            s["trained"][key] = s["trained"].get(key, 0.0) + value
            s["untrained"][key] = s["untrained"].get(key, 0.0) + parts0[key]
        name = f"{frame.scene} {frame.light.upper()}"
        rows.append(np.hstack([tile(frame.color, f"{name} colour in (mean {grey_in.mean():.0f})"),
                               tile(out, f"zero-dce out (mean {grey_out.mean():.0f})"),
                               tile(grey_out, "grey to the frontend")]))
    for s in stats.values():
        n = s.pop("frames")
        for key in ("mean_in", "mean_out", "saturated_in", "saturated_out"):
            s[key] /= n
        for part in ("trained", "untrained"):
            s[part] = {k: v / n for k, v in s[part].items()}
        s["frames"] = n

    args.out.mkdir(parents=True, exist_ok=True)
    sheet = cv2.cvtColor(np.vstack(rows), cv2.COLOR_RGB2BGR)
    atomic_write_bytes(args.out / "before_after.png", cv2.imencode(".png", sheet)[1].tobytes())
    record = {"weights": str(args.weights), "scenes": list(TEST_SCENES), "seed": args.seed,
              "saturated_level": SATURATED, "lights": stats}
    atomic_write_text(args.out / "stats.json", json.dumps(record, indent=2) + "\n")
    for light, s in stats.items():
        print(f"{light}: mean grey {s['mean_in']:.1f} -> {s['mean_out']:.1f}, saturated {100 * s['saturated_out']:.2f}%, "
              f"zero-reference loss {s['untrained']['total']:.4f} (untrained) -> {s['trained']['total']:.4f}")


if __name__ == "__main__":
    main()
