"""What `slam eval-denoise` writes besides results.json: report.md rendered from the results, and the contact
sheets of the outputs side by side.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from denoise.evaluation import DOT_RESIDUAL_THRESHOLD, MARKER_CORNER_TOLERANCE_PX
from viz.report_format import fmt, table

FLAT = "flat grey"  # reference row: the mean of the target everywhere, what an output unrelated to it fits to
LATENCY_SIZE = (640, 480)
SHEET_TILE_WIDTH = 320


# --------------------------------------------------------------------------------------------- contact sheets
def sheet_tile(image: np.ndarray, label: str) -> np.ndarray:
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    size = (SHEET_TILE_WIDTH, round(SHEET_TILE_WIDTH * grey.shape[0] / grey.shape[1]))
    tile = cv2.cvtColor(cv2.resize(np.clip(grey, 0, 255).astype(np.uint8), size, interpolation=cv2.INTER_AREA),
                        cv2.COLOR_GRAY2BGR)
    for colour, width in (((0, 0, 0), 3), ((0, 255, 255), 1)):
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, width, cv2.LINE_AA)
    return tile


def contact_sheet(rows: list[list[np.ndarray]]) -> bytes:
    width = max(len(r) for r in rows)
    blank = np.zeros_like(rows[0][0])
    image = np.vstack([np.hstack(r + [blank] * (width - len(r))) for r in rows])
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("could not encode the contact sheet")
    return buf.tobytes()


def render_markdown(result: dict) -> str:
    sim, lights = result["sim"], result["sim"]["lights"]
    names = list(sim["results"])
    cell = sim["results"]
    lines = ["# Denoiser evaluation", "", f"`{result['command']}`", "",
             f"{result['machine']}; {result['threads']} thread(s) for every method.", "", "## Methods", ""]
    lines += table(["method", "input", "weights", "inference"],
                    [[n, m["input_stream"], m["weights"] or "-", m["backend"]] for n, m in result["methods"].items()])
    if result["skipped"]:
        lines += ["", "Skipped:", *(f"- {n}: {why}" for n, why in result["skipped"].items())]
    lines += ["", "## Simulated test scenes", "", f"{sim['source']}. Scenes: {', '.join(sim['scenes'])}.",
              "Every method is scored on the pixels both cameras see (colour-stream outputs are warped into IR1 "
              "through depth); the colour methods enhance the colour stream, the others IR1 (emitter on). "
              f"`{FLAT}` is a reference, not a method: the target's mean everywhere, which is what the least-squares "
              "fit turns any output unrelated to the target into; scores at or below it mean nothing was recovered.",
              ""]
    history = sim.get("history") or {}
    if history.get("frames"):
        lines += [f"History: {fmt(history['produce_s'], 1)} s producing the frames before the scored ones; feeding "
                  "them to the depth-using methods: " + ", ".join(f"{n} {fmt(v, 1)} s"
                                                                 for n, v in history["feed_s"].items()) + ".", ""]
    header = ["method", *lights]

    def rows(fn) -> list[list[str]]:
        return [[n, *(fn(cell[n][light]) if cell[n].get(light, {}).get("frames") else "n/a" for light in lights)]
                for n in names]

    lines += ["### PSNR (dB) / SSIM after a per-image least-squares gain + offset fit", ""]
    lines += table(header, rows(lambda c: f"{fmt(c['psnr_fitted'])} / {fmt(c['ssim_fitted'], 3)}"))
    lines += ["", "### PSNR (dB) / SSIM as output (no fit)", ""]
    lines += table(header, rows(lambda c: f"{fmt(c['psnr'])} / {fmt(c['ssim'], 3)}"))
    lines += ["", "### Dot residual on the dot pixels (and off them)", "",
              "Share of the simulator's dot-mask pixels where the output, brought to the clean target's mean and "
              "contrast, stands out of its 9×9 neighbourhood (white top-hat) by more than the target does plus "
              f"{DOT_RESIDUAL_THRESHOLD:g} grey levels; in brackets the same share over the other pixels (noise "
              "and artefacts that look like dots). 0 = no dot survives.", ""]
    lines += table(header, rows(lambda c: f"{fmt(c['dot_residual'])} ({fmt(c['dot_residual_off'])})"))
    if any(math.isfinite(c.get("ssim_fitted_nir", math.nan)) for v in cell.values() for c in v.values()):
        lines += ["", "### SSIM against the NIR target after the same fit", "",
                  "The scene as IR1 would see it under even NIR light (the target `--sim-target nir` trains toward); "
                  f"`{FLAT}` fitted onto it is its floor.", ""]
        lines += table(header, rows(lambda c: fmt(c.get("ssim_fitted_nir", float("nan")), 3)))
    lines += ["", "### Contrast kept", "", "The output's standard deviation over the clean target's on the scored "
              "pixels, mean over the frames: 0 = flat, 1 = the target's contrast.", ""]
    lines += table(header, rows(lambda c: fmt(c.get("contrast", float("nan")))))
    lines += ["", "### ArUco (DICT_4X4_50): correct / missed / false positives, of the markers in view", "",
              f"Correct: the id of a marker in view, every corner within {MARKER_CORNER_TOLERANCE_PX:g} px. Rendered "
              "sets ignore detections of markers inside the image that the simulator does not count as in view "
              "(too small, oblique or partly hidden); with --sim folders those count as false positives.", ""]
    lines += table(header, rows(lambda c: f"{c['markers']['correct']} / {c['markers']['missed']} / "
                                           f"{c['markers']['false_positives']} of {c['markers']['in_view']}"))
    lat = result["latency"]
    lines += ["", f"## Latency per {LATENCY_SIZE[0]}×{LATENCY_SIZE[1]} frame", "",
              f"Wall time in one process, {result['threads']} thread(s), after warm-up, rounds alternating between "
              "methods (a shared machine's load is in these figures).", ""]
    lines += table(["method", "mean ms", "std ms", "median ms", "rounds"],
                    [[n, fmt(v["mean_ms"], 1), fmt(v["std_ms"], 1), fmt(v["median_ms"], 1), str(v["rounds"])]
                     for n, v in lat.items()])
    real = result["realir"]
    lines += ["", f"## Real office frames ({real['folder']})", ""]
    if "skipped" in real:
        lines += [f"Skipped: {real['skipped']}."]
    else:
        lines += ["Each emitter-on viewer screenshot is taken to 640×360 and registered onto the raw emitter-off "
                  "frame (also 640×360) by an affine ECC fit of blurred copies, the text overlay masked out; the dots "
                  "are the dot-sized blobs standing 20 grey levels above the emitter-off frame (so raw scores 1 by "
                  "construction). Residual as above, against the emitter-off frame; PSNR/SSIM after the gain/offset "
                  "fit onto it. All methods take the IR frame here (there is no colour frame of this view). Contact "
                  "sheet: realir_sheet.png.", ""]
        frames = real["frames"]
        lines += table(["method", *(f"{k.removeprefix('office_ir_')} residual, PSNR/SSIM" for k in frames)],
                        [[n, *(f"{fmt(f['methods'][n]['dot_residual'])}, {fmt(f['methods'][n]['psnr_fitted'], 1)}"
                               f"/{fmt(f['methods'][n]['ssim_fitted'], 3)}" for f in frames.values())]
                         for n in next(iter(frames.values()))["methods"]])
        lines += ["", "Registration: " + "; ".join(
            f"{k.removeprefix('office_ir_')}: correlation {fmt(f['alignment_ncc'], 3)}, {f['dot_pixels']} dot "
            f"pixels, {100 * f['valid_share']:.0f}% of the frame scored" for k, f in frames.items()) + "."]
    return "\n".join(lines) + "\n"
