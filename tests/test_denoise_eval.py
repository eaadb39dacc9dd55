"""Denoiser evaluation: metrics on constructed images, ArUco counting on drawn and simulator-rendered markers, real-
frame registration, and `slam eval-denoise` end to end on a tiny rendered set."""
from __future__ import annotations

import json
import time

import cv2
import numpy as np
import pytest
import torch

from denoise import eval_command
from denoise.eval_report import FLAT
from denoise.classical import remove_dots
from denoise.evaluation import (count_markers, detect_markers, dot_residual, fit_gain_offset, measure_latency, psnr,
                                score_image, ssim)
from denoise.realir import EMITTER_OFF, EMITTER_ON, OVERLAY, SIZE, load_real_pairs
from denoise.synthetic import dot_pattern, synthetic_albedo
from denoise.weights import build_model, save_weights


def _scene(seed: int = 0, h: int = 120, w: int = 160):
    """(clean uint8, dotted uint8, dot mask) of a synthetic albedo with a D455-like dot pattern added."""
    rng = np.random.default_rng(seed)
    clean = np.round(synthetic_albedo(h, w, rng) * 230).astype(np.uint8)
    dots = dot_pattern(h, w, rng)
    dotted = np.clip(np.round(0.6 * clean + 120 * dots), 0, 255).astype(np.uint8)
    return clean, dotted, dots > 0.15


def test_a_perfect_output_scores_inf_psnr_ssim_one_and_no_residual():
    clean, _, mask = _scene()
    s = score_image(clean, clean, mask)
    assert s.psnr == float("inf") and s.ssim == pytest.approx(1.0, abs=1e-12)
    assert s.psnr_fitted > 100 and s.ssim_fitted == pytest.approx(1.0, abs=1e-9)
    assert s.dot_residual == 0.0 and s.dot_residual_off == 0.0


def test_psnr_of_a_known_error_and_the_gain_offset_fit():
    clean, _, _ = _scene()
    target = clean.astype(float)
    assert psnr(target + 5.0, target) == pytest.approx(20 * np.log10(255 / 5))  # MSE 25
    scaled = 0.5 * target + 40  # same image at another gain and offset: raw scores poorly, the fit undoes it
    assert psnr(scaled, target) < 20
    assert np.abs(fit_gain_offset(scaled, target) - target).max() < 1e-6
    # the fit uses only the masked pixels: garbage outside the mask does not change it
    mask = np.zeros(clean.shape, bool)
    mask[:, : clean.shape[1] // 2] = True
    spoiled = scaled.copy()
    spoiled[~mask] = 255 - spoiled[~mask]
    assert np.abs(fit_gain_offset(spoiled, target, mask) - target)[mask].max() < 1e-6


def test_ssim_agrees_with_the_training_loss_ssim_inside_the_image():
    from denoise.loss import ssim_map

    rng = np.random.default_rng(3)
    x = rng.integers(0, 256, (48, 64)).astype(np.float64)
    y = np.clip(x + rng.normal(0, 30, x.shape), 0, 255)
    inside = np.zeros(x.shape, bool)
    inside[6:-6, 6:-6] = True  # the two differ only in how they treat the border
    reference, _ = ssim_map(torch.from_numpy(x / 255)[None, None], torch.from_numpy(y / 255)[None, None])
    assert ssim(x, y, inside) == pytest.approx(float(reference[0, 0].numpy()[inside].mean()), abs=1e-6)
    assert ssim(x, y) < ssim(x, (x + y) / 2) < 1.0  # less noise, more similar


def test_dot_residual_is_high_on_the_dotted_input_and_gain_invariant():
    clean, dotted, mask = _scene()
    raw = dot_residual(dotted, clean, mask)
    assert raw.on_dots > 0.5 and raw.off_dots < 0.1  # off the mask: only the faint rims of dots
    assert dot_residual(np.clip(dotted * 0.3 + 5, 0, 255), clean, mask).on_dots == pytest.approx(raw.on_dots, abs=0.02)
    # the classical dot remover takes most of them out, a 5×5 median few; a flat image has none
    assert dot_residual(remove_dots(dotted), clean, mask).on_dots < 0.25 * raw.on_dots
    assert dot_residual(cv2.medianBlur(dotted, 5), clean, mask).on_dots > 0.5 * raw.on_dots
    assert dot_residual(np.full(clean.shape, 90.0), clean, mask).on_dots == 0.0
    # a plain "brighter than the target" test would call a flat image dotted; the local-peak test does not
    flat = fit_gain_offset(np.full(clean.shape, 90.0), clean)
    assert np.mean(flat[mask] - clean[mask] > 12) > 0.1


def _draw_marker(marker_id: int, corners: np.ndarray, size=(240, 320)) -> np.ndarray:
    """A DICT_4X4_50 marker drawn (black square and its white quiet zone) with its corners at `corners`."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    side = 60
    marker = cv2.aruco.generateImageMarker(dictionary, marker_id, side)
    src = np.array([[0, 0], [side, 0], [side, side], [0, side]], np.float32)
    H = cv2.getPerspectiveTransform(src, corners.astype(np.float32))
    canvas = np.full(size, 210, np.uint8)
    warped = cv2.warpPerspective(marker, H, size[::-1], borderValue=255)
    quiet = cv2.warpPerspective(np.full((side, side), 255, np.uint8), H, size[::-1]) > 0
    canvas[cv2.dilate(quiet.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0] = 255
    canvas[quiet] = warped[quiet]
    return canvas


def test_aruco_counting_on_a_drawn_marker():
    corners = np.array([[100, 60], [170, 70], [165, 140], [95, 130]], np.float32)
    image = _draw_marker(7, corners)
    found = detect_markers(image)
    assert [m for m, _ in found] == [7]
    assert np.abs(found[0][1] - corners).max() < 2.5  # the corners cv2.aruco reports are where the marker was drawn
    assert vars(count_markers(found, [(7, corners)])) == dict(in_view=1, correct=1, missed=0, false_positives=0)
    off = corners + 10.0
    assert vars(count_markers(found, [(7, off)])) == dict(in_view=1, correct=0, missed=1, false_positives=1)
    assert vars(count_markers(found, [(8, corners)])) == dict(in_view=1, correct=0, missed=1, false_positives=1)
    assert count_markers(found, [], ignore=[(7, corners)]).false_positives == 0
    assert vars(count_markers([], [(7, corners)])) == dict(in_view=1, correct=0, missed=1, false_positives=0)


def test_aruco_counting_on_a_simulator_rendered_marker():
    from datasets.sim import Renderer, d455_rig, flat_wall_scene, lighting_preset, make_material, wall_view_pose

    scene = flat_wall_scene(1.0, make_material("painted-wall", np.random.default_rng(0)))
    scene.add_marker(13, [0.05, 1.0, 1.0], [0, -1, 0], 0.2)
    sim = Renderer(scene, d455_rig(0.5), lighting_preset("well-lit"), device_seed=0).render(wall_view_pose(), 0)
    assert [m for m, _ in sim.markers] == [13]
    counts = count_markers(detect_markers(sim.ir), sim.markers)
    assert (counts.correct, counts.false_positives) == (1, 0)
    assert count_markers(detect_markers(np.zeros_like(sim.ir)), sim.markers).missed == 1


def test_latency_alternates_rounds_and_reports_mean_std_median():
    calls = []

    def slow():
        calls.append("slow")
        time.sleep(0.004)

    stats = measure_latency({"slow": slow, "fast": lambda: calls.append("fast")}, rounds=3, warmup=1)
    assert calls == ["slow", "fast"] + ["slow", "fast"] * 3
    assert stats["slow"].median_ms >= 4.0 > stats["fast"].median_ms
    assert stats["slow"].rounds == 3 and stats["slow"].std_ms >= 0


@pytest.fixture
def realir_folder(tmp_path):
    """A stand-in for ../shared/realir: a 16-bit emitter-off frame and emitter-on "screenshots" of the same view,
    shifted, re-exposed, cropped, dotted and overlaid with text as the viewer's are."""
    rng = np.random.default_rng(5)
    h, w = 720, 1280
    albedo = cv2.resize(synthetic_albedo(360, 640, rng), (w, h))
    off = np.round(albedo * 200 + 20)
    cv2.imwrite(str(tmp_path / EMITTER_OFF), off.astype(np.uint16))
    dots = dot_pattern(h + 40, w + 40, rng, spacing=11.0, sigma=1.8)
    shifts = [(6, -4), (-3, 5), (0, 0)]
    for name, (dx, dy), gain in zip(EMITTER_ON, shifts, (1.0, 0.8, 0.4)):
        moved = cv2.warpAffine(albedo, np.float32([[1, 0, dx], [0, 1, dy]]), (w, h), borderMode=cv2.BORDER_REFLECT)
        on = np.clip(gain * (moved * 200 + 20) + 90 * dots[20:20 + h, 20:20 + w], 0, 255).astype(np.uint8)[:715]
        cv2.putText(on, "Exposure (1,2,3...9)", (5, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 255, 2)
        cv2.imwrite(str(tmp_path / name), on)
    return tmp_path


def test_real_frames_are_registered_onto_the_emitter_off_frame(realir_folder):
    pairs = load_real_pairs(realir_folder)
    assert [p.emitter_on.shape for p in pairs] == [SIZE[::-1]] * 3
    x, y, w, h = OVERLAY
    for pair in pairs:
        assert pair.alignment_ncc > 0.95  # of blurred copies, the dots included
        assert not pair.valid[y + 4:y + h - 4, x + 4:x + w - 4].any()  # the overlay (moved ≤ 3 px) is never scored
        assert 0.005 < pair.dot_mask.mean() < 0.3
        assert dot_residual(pair.emitter_on, pair.emitter_off, pair.dot_mask, pair.valid).on_dots == 1.0


def test_align_undoes_a_shift_and_a_change_of_exposure():
    from denoise.realir import align

    rng = np.random.default_rng(2)
    fixed = np.round(cv2.GaussianBlur(synthetic_albedo(180, 240, rng), (0, 0), 1.5) * 200 + 20).astype(np.uint8)
    moved = cv2.warpAffine(fixed, np.float32([[1, 0, 3.5], [0, 1, -2.0]]), (240, 180), borderMode=cv2.BORDER_REFLECT)
    aligned, valid, ncc = align(np.clip(0.6 * moved + 30, 0, 255).astype(np.uint8), fixed, np.ones(fixed.shape, bool))
    residual = np.abs(fit_gain_offset(aligned, fixed, valid) - fixed)[valid]
    before = np.abs(fit_gain_offset(moved, fixed, valid) - fixed)[valid]
    assert ncc > 0.99 and valid.mean() > 0.9
    assert np.median(residual) < 1.5 < np.median(before)


@pytest.mark.slow
def test_eval_denoise_quick_writes_report_json_and_sheets(tmp_path, monkeypatch, capsys, realir_folder):
    from slam import cli

    torch.manual_seed(0)
    save_weights(tmp_path / "unet.pt", "unet", build_model("unet"))
    monkeypatch.setitem(cli.COMMANDS, "eval-denoise", ("denoise.eval_command", "score denoisers"))
    monkeypatch.setattr(eval_command, "default_weights_path", lambda name: tmp_path / "none" / f"{name}.pt")
    out = tmp_path / "eval"
    rc = cli.main(["eval-denoise", "--out", str(out), "--quick", "--scale", "0.25", "--scenes", "test-office",
                   "--lights", "well-lit", "ell", "--methods", "raw", "ir-classical", "ir-fusion", "clahe", "unet",
                   "clear-ir",
                   "--weights", f"unet={tmp_path / 'unet.pt'}", "--threads", "1", "--rounds", "1",
                   "--realir", str(realir_folder)])
    assert rc == 0
    assert "skipped clear-ir: no weights file" in capsys.readouterr().err
    result = json.loads((out / "results.json").read_text())
    assert set(result["skipped"]) == {"clear-ir"}
    assert result["methods"]["unet"]["weights"] == str(tmp_path / "unet.pt")
    sim = result["sim"]["results"]
    assert set(sim) == {"raw", "ir-classical", "ir-fusion", "clahe", "unet", FLAT}
    history = result["sim"]["history"]  # ir-fusion fuses frames: fed the default history
    assert history["frames"] == 8 and history["produce_s"] > 0 and history["feed_s"]["ir-fusion"] > 0
    assert sim[FLAT]["ell"]["contrast"] == 0 and sim["raw"]["ell"]["contrast"] > 0.5
    assert 0 < sim[FLAT]["ell"]["ssim_fitted_nir"] < 1  # the rendered set scores against the NIR target too
    assert all(set(v) == {"well-lit", "ell"} and v["ell"]["frames"] == 1 for v in sim.values())
    # the dotted input keeps its dots, the dot remover does not
    assert sim["raw"]["ell"]["dot_residual"] > 0.2 > sim["ir-classical"]["ell"]["dot_residual"]
    assert sim["ir-classical"]["well-lit"]["psnr_fitted"] > sim[FLAT]["well-lit"]["psnr_fitted"]
    assert set(result["latency"]) == {"raw", "ir-classical", "ir-fusion", "clahe", "unet"}
    assert result["latency"]["unet"]["median_ms"] > result["latency"]["raw"]["median_ms"]
    real = result["realir"]["frames"]
    assert len(real) == 3 and all(f["methods"]["raw"]["dot_residual"] == 1.0 for f in real.values())
    report = (out / "report.md").read_text()
    assert "clear-ir: no weights file" in report and "| ir-classical |" in report and "History: " in report
    assert "SSIM against the NIR target" in report
    for sheet in ("sim_sheet.png", "realir_sheet.png"):
        assert cv2.imread(str(out / sheet)) is not None


@pytest.mark.parametrize("argv, message", [
    (["--methods", "nope"], "--methods: unknown nope"),
    (["--weights", "unet"], "--weights unet: expected NAME=FILE"),
    (["--methods", "raw", "--weights", "unet=x.pt"], "--weights given for unet"),
    (["--frames", "0"], "--frames must be >= 1"),
    (["--sim", "/nonexistent/run"], "--sim /nonexistent/run: no such folder"),
    (["--history", "-1"], "--history must be >= 0"),
    (["--history-decimate", "0"], "--history-decimate must be >= 1"),
])
def test_eval_denoise_bad_flags_exit_2_with_one_line(tmp_path, monkeypatch, capsys, argv, message):
    from slam import cli

    monkeypatch.setitem(cli.COMMANDS, "eval-denoise", ("denoise.eval_command", "score denoisers"))
    assert cli.main(["eval-denoise", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_eval_denoise_scores_slam_sim_folders(tmp_path, monkeypatch):
    from slam import cli

    monkeypatch.setitem(cli.COMMANDS, "eval-denoise", ("denoise.eval_command", "score denoisers"))
    run = tmp_path / "run"
    assert cli.main(["sim", "--scene", "test-lab", "--seq", "fb", "--light", "ell", "--max-frames", "3",
                     "--emitter", "alternating", "--out", str(run)]) == 0
    out = tmp_path / "eval"
    assert cli.main(["eval-denoise", "--out", str(out), "--sim", str(run), "--methods", "raw", "ir-classical",
                     "--rounds", "1", "--threads", "1", "--realir", str(tmp_path / "no-realir")]) == 0
    result = json.loads((out / "results.json").read_text())
    assert result["sim"]["scenes"] == ["test-lab"] and result["sim"]["lights"] == ["ell"]
    assert result["sim"]["results"]["raw"]["ell"]["frames"] == 2  # frames 0 and 2: the emitter-on ones
    assert result["sim"]["results"]["raw"]["ell"]["dot_residual"] > 0.2
    assert "does not exist" in result["realir"]["skipped"]
