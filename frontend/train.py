"""SuperPoint training in its three steps (DeTone et al. 2018): MagicPoint on synthetic shapes, homographic adaptation
of real(-ish) frames into pseudo-labels, then joint detector + descriptor training on homography-warped pairs.

Batches are drawn from a numpy generator seeded by (seed, step), so a resumed run sees exactly the batches the
uninterrupted run would have seen. Weights are written in the superpoint_v1.pth layout with a JSON record beside.
"""
from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from datasets.provenance import portable_command, portable_values
from datasets.atomic import atomic_path, atomic_write_text
from datasets.errors import InputError
from frontend.homography import HomographyConfig, sample_homography, valid_mask, warp_images, warp_points
from frontend.keypoints import cell_heatmap, detect_peaks
from frontend.superpoint import CELL, SuperPointNet, load_superpoint_state, pad_to_cell, random_superpoint
from frontend.synthetic_shapes import corner_labels, render_synthetic

STAGES = ("shapes", "joint", "aliked-labels")  # aliked-labels: frontend.aliked_labels


@dataclass(frozen=True)
class TrainConfig:
    """Everything that shapes a run; a checkpoint resumes only under the same config (steps may grow).

    descriptor_weight is λ of the paper's eq. 2. The paper's 1e-4 leaves the descriptor term, averaged over cell
    pairs as in its eq. 4, orders of magnitude below the detector term at our crop sizes, so it is a knob here.
    """

    stage: str = "shapes"
    steps: int = 50_000
    batch_size: int = 16
    height: int = 120
    width: int = 160
    lr: float = 1e-3
    seed: int = 0
    checkpoint_every: int = 500
    homography: HomographyConfig = field(default_factory=HomographyConfig)
    positive_margin: float = 1.0  # m_p, eq. 5
    negative_margin: float = 0.2  # m_n, eq. 5
    positive_weight: float = 250.0  # λ_d, eq. 5
    descriptor_weight: float = 1.0
    noise: float = 6.0  # grey-level σ of the photometric noise
    grad_clip: float = 1.0  # max gradient norm (0: off); the BN-free VGG spikes under Adam at 1e-3 without it

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise InputError(f"training stage {self.stage!r} unknown; choose {', '.join(STAGES)}")
        if self.height % CELL or self.width % CELL:
            raise InputError(f"training crop {self.height}×{self.width} must be a multiple of {CELL} pixels")
        if self.steps < 1 or self.batch_size < 1:
            raise InputError("training needs at least one step and a batch of at least one")

    @staticmethod
    def tiny(stage: str = "shapes", **changes) -> TrainConfig:
        """A few steps on 64×64 crops: exercises every code path in seconds (tests, smoke runs)."""
        return dataclasses.replace(TrainConfig(stage=stage, steps=3, batch_size=2, height=64, width=64,
                                               checkpoint_every=2), **changes)


@dataclass
class LabelledImage:
    """A grey frame with its pseudo-ground-truth keypoints (N×2 float32 pixels): from homographic adaptation (joint
    stage), or H×W×2 views of one frame, (CLEAR-IR output, clean target), with ALIKED's keypoints (aliked-labels)."""

    image: np.ndarray
    keypoints: np.ndarray


@dataclass
class TrainResult:
    weights: Path
    metadata: Path
    final_loss: float


# ---------------------------------------------------------------------------------------------------------- losses

def cell_valid(mask: torch.Tensor) -> torch.Tensor:
    """(B,1,H,W) pixel mask → (B,Hc,Wc) True where every pixel of the cell is valid."""
    return (-F.max_pool2d(-mask, CELL))[:, 0] > 0.5


def detector_loss(logits: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """65-way cross-entropy per 8×8 cell (eq. 3), averaged over valid cells."""
    per_cell = F.cross_entropy(logits, labels, reduction="none")
    if valid is None:
        return per_cell.mean()
    weight = valid.float()
    return (per_cell * weight).sum() / weight.sum().clamp_min(1.0)


def cell_centres(hc: int, wc: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """(Hc·Wc, 2) pixel centres of the cells, row-major."""
    ys, xs = torch.meshgrid(torch.arange(hc, device=device), torch.arange(wc, device=device), indexing="ij")
    return torch.stack([xs, ys], -1).view(-1, 2).double() * CELL + (CELL - 1) / 2


def descriptor_loss(desc0: torch.Tensor, desc1: torch.Tensor, homographies: torch.Tensor, valid1: torch.Tensor,
                    config: TrainConfig) -> torch.Tensor:
    """SuperPoint's descriptor hinge loss (DeTone et al. 2018, eqs. 4–5) over all cell pairs of an image pair.

    Cells (i in image 0, j in image 1) correspond when H·centre_i lies less than one cell size from centre_j:
    l = λ_d · s · max(0, m_p − d_iᵀd_j) + (1 − s) · max(0, d_iᵀd_j − m_n), averaged over pairs whose cell j is valid.
    """
    b, _, hc, wc = desc0.shape
    d0 = F.normalize(desc0, dim=1).flatten(2)
    d1 = F.normalize(desc1, dim=1).flatten(2)
    centres = cell_centres(hc, wc, desc0.device)
    homog = torch.cat([centres, torch.ones_like(centres[:, :1])], 1)
    warped = homog[None] @ homographies.transpose(1, 2)
    warped = warped[..., :2] / warped[..., 2:3]
    # the paper's "≤ 8" taken strictly, so an exact one-cell shift does not also pair the neighbours 8 px away
    corresponds = (torch.cdist(warped, centres[None].expand(b, -1, -1)) < CELL).float()
    dot = d0.transpose(1, 2) @ d1
    loss = (config.positive_weight * corresponds * F.relu(config.positive_margin - dot)
            + (1 - corresponds) * F.relu(dot - config.negative_margin))
    weight = cell_valid(valid1).view(b, 1, -1).float().expand_as(loss)
    return (loss * weight).sum() / weight.sum().clamp_min(1.0)


# ----------------------------------------------------------------------------------------------------------- batches

def photometric(rng: np.random.Generator, image: np.ndarray, noise: float) -> np.ndarray:
    """Random contrast, brightness, blur and Gaussian noise on a grey image (float32 0–255 out)."""
    img = image.astype(np.float32)
    img = (img - img.mean()) * rng.uniform(0.6, 1.4) + img.mean() + rng.uniform(-30, 30)
    if rng.random() < 0.5:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.2))
    img = img + rng.normal(0, rng.uniform(0, noise), img.shape)
    return np.clip(img, 0, 255).astype(np.float32)


def to_batch(images: Sequence[np.ndarray]) -> torch.Tensor:
    """Grey images (uint8 or float 0–255) → (B,1,H,W) float32 in [0, 1]."""
    return torch.from_numpy(np.stack(images)[:, None].astype(np.float32) / 255.0)


def shapes_batch(rng: np.random.Generator, config: TrainConfig) -> dict[str, torch.Tensor]:
    """Synthetic shapes with their corner labels."""
    samples = [render_synthetic(rng, config.height, config.width, noise=config.noise) for _ in range(config.batch_size)]
    labels = [corner_labels(s.corners, config.height, config.width, CELL, rng) for s in samples]
    return {"image": to_batch([photometric(rng, s.image, config.noise) for s in samples]),
            "labels": torch.from_numpy(np.stack(labels))}


def random_crop(rng: np.random.Generator, sample: LabelledImage, height: int, width: int) -> LabelledImage:
    h, w = sample.image.shape[:2]
    if h < height or w < width:
        raise InputError(f"training frame of {w}×{h} is smaller than the {width}×{height} crop")
    y0, x0 = int(rng.integers(0, h - height + 1)), int(rng.integers(0, w - width + 1))
    kp = sample.keypoints - np.array([x0, y0], np.float32)
    keep = (kp[:, 0] >= 0) & (kp[:, 1] >= 0) & (kp[:, 0] <= width - 1) & (kp[:, 1] <= height - 1)
    return LabelledImage(sample.image[y0:y0 + height, x0:x0 + width], kp[keep])


def pair_batch(rng: np.random.Generator, config: TrainConfig,
               labelled: Sequence[LabelledImage]) -> dict[str, torch.Tensor]:
    """Crops of pseudo-labelled frames and their warps by random homographies, with labels for both.

    A two-view sample (H×W×2) shows one view, drawn at random, unwarped and the other warped, so the descriptors of
    the dark CLEAR-IR output learn to match the clean target's and the other way round.
    """
    h, w = config.height, config.width
    images0, images1, labels0, labels1, homs = [], [], [], [], []
    for _ in range(config.batch_size):
        crop = random_crop(rng, labelled[int(rng.integers(len(labelled)))], h, w)
        hom = sample_homography(rng, h, w, config.homography)
        warped = cv2.warpPerspective(crop.image, hom, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
        kp1 = warp_points(hom, crop.keypoints)
        image0, image1 = crop.image, warped
        if crop.image.ndim == 3:
            first = int(rng.integers(2))
            image0, image1 = crop.image[..., first], warped[..., 1 - first]
        images0.append(photometric(rng, image0, config.noise))
        images1.append(photometric(rng, image1, config.noise))
        labels0.append(corner_labels(crop.keypoints, h, w, CELL, rng))
        labels1.append(corner_labels(kp1, h, w, CELL, rng))
        homs.append(hom)
    hom_t = torch.from_numpy(np.stack(homs))
    return {"image0": to_batch(images0), "image1": to_batch(images1),
            "labels0": torch.from_numpy(np.stack(labels0)), "labels1": torch.from_numpy(np.stack(labels1)),
            "homography": hom_t, "valid1": valid_mask(hom_t, config.batch_size, h, w)}


def shapes_loss(net: SuperPointNet, batch: dict[str, torch.Tensor], config: TrainConfig) -> dict[str, torch.Tensor]:
    logits, _ = net(batch["image"])
    det = detector_loss(logits, batch["labels"])
    return {"loss": det, "detector": det}


def joint_loss(net: SuperPointNet, batch: dict[str, torch.Tensor], config: TrainConfig) -> dict[str, torch.Tensor]:
    """Eq. 2: L_p(X, Y) + L_p(X', Y') + λ L_d(D, D', S); both images go through the network as one batch."""
    b = batch["image0"].shape[0]
    logits, desc = net(torch.cat([batch["image0"], batch["image1"]]))
    det = detector_loss(logits[:b], batch["labels0"]) + detector_loss(logits[b:], batch["labels1"],
                                                                      cell_valid(batch["valid1"]))
    des = descriptor_loss(desc[:b], desc[b:], batch["homography"], batch["valid1"], config)
    return {"loss": det + config.descriptor_weight * des, "detector": det, "descriptor": des}


# ------------------------------------------------------------------------------------------ homographic adaptation

def superpoint_heatmap(net: SuperPointNet) -> Callable[[torch.Tensor], torch.Tensor]:
    """The detector probability map (B,1,H,W) of a network, for any image size."""
    def heatmap(images: torch.Tensor) -> torch.Tensor:
        h, w = images.shape[-2:]
        return cell_heatmap(net(pad_to_cell(images))[0], CELL)[..., :h, :w]
    return heatmap


@torch.inference_mode()
def adapted_heatmap(heatmap_fn: Callable[[torch.Tensor], torch.Tensor], image: np.ndarray, rng: np.random.Generator,
                    *, num_homographies: int = 100, config: HomographyConfig = HomographyConfig(), batch: int = 4,
                    erode: int = 3, device: torch.device | str = "cpu") -> np.ndarray:
    """Average of a detector's heatmap over random warps of the image, each warped back (SuperPoint, Sec. 5).

    The identity counts once; warped heatmaps contribute only inside their valid region, eroded by `erode` pixels
    so the artificial edge of the black padding adds no corners.
    """
    h, w = image.shape
    x = torch.from_numpy(image).to(device, torch.float32)[None, None] / 255.0
    total = heatmap_fn(x)[0, 0].double()
    count = torch.ones_like(total)
    for start in range(0, num_homographies, batch):
        k = min(batch, num_homographies - start)
        homs = torch.from_numpy(np.stack([sample_homography(rng, h, w, config) for _ in range(k)])).to(device)
        mask = valid_mask(homs, k, h, w, device)
        if erode > 0:
            mask = -F.max_pool2d(-mask, 2 * erode + 1, stride=1, padding=erode)
        warped_heat = heatmap_fn(warp_images(x.expand(k, -1, -1, -1), homs)) * mask
        inverse = torch.linalg.inv(homs)
        total += warp_images(warped_heat, inverse).sum((0, 1)).double()
        count += warp_images(mask, inverse).sum((0, 1)).double()
    return (total / count).float().cpu().numpy()


def pseudo_label(net: SuperPointNet, images: Iterable[np.ndarray], *, num_homographies: int = 100, seed: int = 0,
                 config: HomographyConfig = HomographyConfig(), threshold: float = 0.015, nms_radius: int = 4,
                 border: int = 4, top_k: int = 1000, progress: bool = True) -> Iterator[LabelledImage]:
    """Homographic adaptation over a stream of grey uint8 frames (e.g. simulator frames): one LabelledImage each."""
    rng = np.random.default_rng(seed)
    net.eval()
    device = next(net.parameters()).device
    heatmap_fn = superpoint_heatmap(net)
    for image in tqdm(images, desc="homographic adaptation", unit="frame", disable=not progress):
        if image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError(f"pseudo_label expects grey uint8 frames, got {image.dtype} {image.shape}")
        heatmap = adapted_heatmap(heatmap_fn, image, rng, num_homographies=num_homographies, config=config,
                                  device=device)
        (xy, _), = detect_peaks(torch.from_numpy(heatmap)[None, None], nms_radius=nms_radius, threshold=threshold,
                                border=border, top_k=top_k)
        yield LabelledImage(image, xy.numpy().astype(np.float32))


# --------------------------------------------------------------------------------------------- loop and checkpoints

def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _config_record(config: TrainConfig) -> dict:
    """The settings a checkpoint must share with the run resuming it (length and save cadence may change)."""
    record = dataclasses.asdict(config)
    record.pop("steps")
    record.pop("checkpoint_every")
    return record


def _load_checkpoint(path: Path, config: TrainConfig) -> dict:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise InputError(f"{path}: unreadable training checkpoint ({type(e).__name__}); "
                         "delete it or drop --resume") from None
    stored = json.loads(state.get("config", "{}"))
    current = json.loads(json.dumps(_config_record(config)))  # tuples → lists, as stored
    if stored != current:
        changed = sorted(k for k in set(stored) | set(current) if stored.get(k) != current.get(k))
        raise InputError(f"{path}: checkpoint was made with a different configuration ({', '.join(changed)})")
    return state


def train(config: TrainConfig, out_dir: str | Path, *, labelled: Sequence[LabelledImage] | None = None,
          init: str | Path | None = None, resume: bool = False, command: str = "", progress: bool = True,
          device: str = "cpu", extra_metadata: dict | None = None) -> TrainResult:
    """Run one stage to `config.steps` steps; writes superpoint_<stage>.pth + .json and a resumable checkpoint.

    Batches are built on the CPU (numpy, cv2) and moved to `device` for the network.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if config.stage != "shapes" and not labelled:
        raise InputError(f"the {config.stage} stage needs labelled frames (--images or --recordings)")
    checkpoint_path = out_dir / f"checkpoint_{config.stage}.pt"
    net = random_superpoint(config.seed)
    if init is not None:
        net.load_state_dict(load_superpoint_state(init))
    net.to(torch.device(device))
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    start, final_loss = 0, float("nan")
    if resume and checkpoint_path.exists():
        state = _load_checkpoint(checkpoint_path, config)
        net.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        start, final_loss = int(state["step"]), float(state["loss"])
    net.train()

    make_batch: Callable[[np.random.Generator], dict[str, torch.Tensor]]
    if config.stage == "shapes":
        make_batch, loss_fn = (lambda rng: shapes_batch(rng, config)), shapes_loss
    else:
        make_batch, loss_fn = (lambda rng: pair_batch(rng, config, labelled)), joint_loss

    def save_checkpoint(step: int) -> None:
        with atomic_path(checkpoint_path) as tmp:
            torch.save({"model": net.state_dict(), "optimizer": optimizer.state_dict(), "step": step,
                        "loss": final_loss, "config": json.dumps(_config_record(config))}, tmp)

    bar = tqdm(range(start, config.steps), desc=f"train {config.stage}", unit="step", disable=not progress,
               initial=start, total=config.steps)
    for step in bar:
        batch = {k: v.to(device) for k, v in make_batch(np.random.default_rng([config.seed, step])).items()}
        parts = loss_fn(net, batch, config)
        optimizer.zero_grad(set_to_none=True)
        parts["loss"].backward()
        if config.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
        optimizer.step()
        final_loss = float(parts["loss"].detach())
        bar.set_postfix({k: f"{float(v.detach()):.4f}" for k, v in parts.items()})
        if (step + 1) % config.checkpoint_every == 0 or step + 1 == config.steps:
            save_checkpoint(step + 1)

    weights = out_dir / f"superpoint_{config.stage}.pth"
    with atomic_path(weights) as tmp:
        torch.save({k: v.cpu() for k, v in net.state_dict().items()}, tmp)
    metadata = weights.with_suffix(".pth.json")
    record = {
        "weights": weights.name, "sha256": file_sha256(weights), "layout": "superpoint_v1", "stage": config.stage,
        "steps": config.steps, "seed": config.seed, "config": portable_values(dataclasses.asdict(config)), "command": portable_command(command),
        "init": None if init is None else {"path": str(init), "sha256": file_sha256(Path(init))},
        "final_loss": final_loss, "torch": torch.__version__,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        **(extra_metadata or {}),
    }
    atomic_write_text(metadata, json.dumps(record, indent=2) + "\n")
    return TrainResult(weights, metadata, final_loss)
