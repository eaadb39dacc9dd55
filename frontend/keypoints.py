"""Dense-map → sparse-keypoint operations shared by the network extractors and training (vectorised torch)."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def nms_mask(heatmap: torch.Tensor, radius: int) -> torch.Tensor:
    """True where a (B,1,H,W) heatmap is the maximum of its (2r+1)² window: max-pool NMS, one pass, no loops.

    The square max-pool is done as a row pass then a column pass (same result, 2k instead of k² comparisons).
    """
    if radius <= 0:
        return torch.ones_like(heatmap, dtype=torch.bool)
    k = 2 * radius + 1
    rows = F.max_pool2d(heatmap, kernel_size=(1, k), stride=1, padding=(0, radius))
    local_max = F.max_pool2d(rows, kernel_size=(k, 1), stride=1, padding=(radius, 0))
    return heatmap == local_max


def border_mask(height: int, width: int, border: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """(H,W) True at least `border` pixels from the edge."""
    mask = torch.zeros(height, width, dtype=torch.bool, device=device)
    if 2 * border < height and 2 * border < width:
        mask[border:height - border, border:width - border] = True
    return mask


def refine_subpixel(heatmap: torch.Tensor, yx: torch.Tensor) -> torch.Tensor:
    """Sub-pixel (x, y) of integer peaks `yx` (N,2) on an (H,W) heatmap by a 1-D parabola fit per axis.

    The vertex of the parabola through (−1, l), (0, c), (1, r) lies at (l − r) / (2 (l − 2c + r)); it is clamped to
    half a pixel so a flat or noisy neighbourhood cannot move a peak out of its own pixel.
    """
    h, w = heatmap.shape
    y, x = yx[:, 0], yx[:, 1]
    c = heatmap[y, x]
    left = heatmap[y, (x - 1).clamp(min=0)]
    right = heatmap[y, (x + 1).clamp(max=w - 1)]
    up = heatmap[(y - 1).clamp(min=0), x]
    down = heatmap[(y + 1).clamp(max=h - 1), x]

    def vertex(minus: torch.Tensor, plus: torch.Tensor) -> torch.Tensor:
        curvature = minus - 2 * c + plus
        safe = torch.where(curvature < 0, curvature, torch.full_like(curvature, -1.0))
        offset = torch.where(curvature < 0, 0.5 * (minus - plus) / safe, torch.zeros_like(c))
        return offset.clamp(-0.5, 0.5)

    return torch.stack([x.to(heatmap.dtype) + vertex(left, right), y.to(heatmap.dtype) + vertex(up, down)], dim=1)


def detect_peaks(
    heatmap: torch.Tensor, *, nms_radius: int, threshold: float, border: int, top_k: int, subpixel: bool = True
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Keypoints of a (B,1,H,W) heatmap: local maxima above threshold, off the border, top-k, sub-pixel.

    Returns per image (keypoints N×2 float xy, scores N), strongest first.
    """
    b, _, h, w = heatmap.shape
    keep = nms_mask(heatmap, nms_radius) & (heatmap > threshold)
    keep &= border_mask(h, w, border, heatmap.device)[None, None]
    results = []
    for i in range(b):
        yx = keep[i, 0].nonzero()
        scores = heatmap[i, 0, yx[:, 0], yx[:, 1]]
        if 0 < top_k < len(scores):
            scores, order = torch.topk(scores, top_k)
        else:
            scores, order = torch.sort(scores, descending=True)
        yx = yx[order]
        xy = refine_subpixel(heatmap[i, 0], yx) if subpixel else yx.flip(1).to(heatmap.dtype)
        results.append((xy, scores))
    return results


def sample_descriptors(descriptor_map: torch.Tensor, keypoints: torch.Tensor, cell: int) -> torch.Tensor:
    """Bilinearly sample a (D,Hc,Wc) coarse descriptor map at N×2 pixel keypoints; unit-norm N×D result.

    Coarse cell j covers pixels cell·j … cell·j + cell − 1, so its centre sits at pixel cell·j + (cell − 1)/2.
    """
    d, hc, wc = descriptor_map.shape
    coarse = (keypoints - (cell - 1) / 2) / cell
    scale = torch.tensor([max(wc - 1, 1), max(hc - 1, 1)], dtype=keypoints.dtype, device=keypoints.device)
    grid = (coarse / scale * 2 - 1).view(1, 1, -1, 2).to(descriptor_map.dtype)
    sampled = F.grid_sample(descriptor_map[None], grid, mode="bilinear", padding_mode="border", align_corners=True)
    return F.normalize(sampled.view(d, -1).t(), dim=1)


def cell_heatmap(logits: torch.Tensor, cell: int = 8) -> torch.Tensor:
    """(B, cell²+1, Hc, Wc) detector logits → (B,1,H,W) probabilities: softmax, drop the dustbin, depth-to-space."""
    prob = torch.softmax(logits, dim=1)[:, :-1]
    return F.pixel_shuffle(prob, cell)
