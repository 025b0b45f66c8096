#!/usr/bin/env python3
"""Draw the visual prompt of a `gaze2act bench render --save-case DIR` case with OpenCV-Python, the
way a Python user would, and time it the same way as the Rust bench.

    python3 scripts/bench_render_opencv.py DIR

Reads DIR/image.png, DIR/mask.png and DIR/point.json (point, iteration count and prompt settings).
Per frame: cv2.findContours + cv2.drawContours (same thickness and colour) for the contour; a
full-frame Gaussian exp(-d^2 / 2 sigma^2) in numpy, cut at the same radius and masked, coloured with
cv2.applyColorMap(COLORMAP_JET) and blended with weight alpha * H, like the Rust renderer. Drawn
in place on one frame per iteration, as the Rust bench does.

Prints one JSON line on stdout, {"stage":"render-opencv-python","size":..,"iters":..,
"median_ms":..,"p90_ms":..}; writes DIR/opencv.png and says on stderr how far it is from
DIR/rust.png (the contour differs by design: OpenCV draws round-capped thick lines, the Rust band
is a Chebyshev distance band).
"""

import json
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

WARMUP = 5


def render(frame, mask, grid_x, grid_y, case):
    """Draws onto `frame` (BGR, uint8) in place."""
    mode = case["mode"]
    u, v = case["u"], case["v"]
    h, w = mask.shape
    if "heatmap" in mode:
        col, row = int(math.floor(u)), int(math.floor(v))
        if 0 <= col < w and 0 <= row < h and mask[row, col]:
            sigma = case["sigma_px"]
            d2 = (grid_x - u) ** 2 + (grid_y - v) ** 2
            heat = np.exp(-d2 / (2.0 * sigma * sigma))
            heat[d2 > (case["heatmap_cutoff_sigmas"] * sigma) ** 2] = 0.0
            heat *= mask > 0
            colour = cv2.applyColorMap((heat * 255.0 + 0.5).astype(np.uint8), cv2.COLORMAP_JET)
            weight = (case["heatmap_alpha"] * heat)[..., None]
            f = frame.astype(np.float32)
            frame[:] = (f + weight * (colour.astype(np.float32) - f) + 0.5).astype(np.uint8)
    if "contour" in mode:
        contours = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)[-2]
        r, g, b = case["colour"]
        cv2.drawContours(frame, contours, -1, (b, g, r), case["thickness_px"])


def nearest_rank(sorted_ms, q):
    rank = min(max(math.ceil(q * len(sorted_ms)), 1), len(sorted_ms))
    return sorted_ms[rank - 1]


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: bench_render_opencv.py CASE_DIR (from gaze2act bench render --save-case)")
    case_dir = Path(sys.argv[1])
    case = json.loads((case_dir / "point.json").read_text())
    image = cv2.imread(str(case_dir / "image.png"), cv2.IMREAD_COLOR)
    mask_img = cv2.imread(str(case_dir / "mask.png"), cv2.IMREAD_GRAYSCALE)
    if image is None or mask_img is None:
        sys.exit(f"cannot read image.png / mask.png in {case_dir}")
    mask = (mask_img >= 128).astype(np.uint8)
    h, w = mask.shape
    # The pixel-centre grid does not depend on the point: built once, outside the timing.
    grid_y, grid_x = np.mgrid[0:h, 0:w].astype(np.float32) + 0.5

    once = image.copy()
    render(once, mask, grid_x, grid_y, case)
    cv2.imwrite(str(case_dir / "opencv.png"), once)
    rust = cv2.imread(str(case_dir / "rust.png"), cv2.IMREAD_COLOR)
    if rust is not None and rust.shape == once.shape:
        diff = np.abs(rust.astype(np.int16) - once.astype(np.int16)).max(axis=2)
        changed = (rust != image).any(axis=2) | (once != image).any(axis=2)
        print(
            f"opencv vs rust: {int((diff > 2).sum())} of {int(changed.sum())} prompt pixels differ by "
            f"more than 2 levels (max {int(diff.max())})",
            file=sys.stderr,
        )

    frame = image.copy()
    iters = int(case["iters"])
    for _ in range(WARMUP):
        render(frame, mask, grid_x, grid_y, case)
    samples = []
    for _ in range(iters):
        start = time.perf_counter()
        render(frame, mask, grid_x, grid_y, case)
        samples.append((time.perf_counter() - start) * 1e3)
    samples.sort()
    n = len(samples)
    median = samples[n // 2] if n % 2 else (samples[n // 2 - 1] + samples[n // 2]) / 2
    line = {
        "stage": "render-opencv-python",
        "size": case["size"],
        "iters": n,
        "median_ms": round(median, 4),
        "p90_ms": round(nearest_rank(samples, 0.9), 4),
    }
    print(
        f"opencv {cv2.__version__}, numpy {np.__version__}, python {sys.version.split()[0]}",
        file=sys.stderr,
    )
    print(json.dumps(line, separators=(",", ":")))


if __name__ == "__main__":
    main()
