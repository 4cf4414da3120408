"""Superpixels and descriptors on the real 854x480 Nordland frames, on one core.

For every backend at 1,000 and 2,500 requested segments: the median per-image segmentation
time (over the frames, at least 5), the actual counts, the boundary recall against Canny
edges (share of edge pixels within 2 px of a superpixel boundary) and the ratio of time
against scikit-image's slic at the same count; then the descriptor time at both counts,
against a pure-numpy formulation of U-SURF measured in the same run.

    python benchmarks/bench_superpixels.py [--data DIR] [--frames 6]
"""

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np
from scipy import ndimage
from threadpoolctl import threadpool_limits

from spacp import SuperpixelDescriptor
from spacp._usurf import _G, PATCH
from spacp._validation import to_float_rgb
from spacp.datasets import load_nordland
from spacp.descriptors import surf_scale
from spacp.plotting import segmentation_boundaries
from spacp.segmentation import BACKENDS, segment


def boundary_recall(image, labels, tolerance=2):
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    edges = cv2.Canny(cv2.GaussianBlur(grey, (5, 5), 1.0), 50, 150) > 0
    near = ndimage.binary_dilation(segmentation_boundaries(labels),
                                   iterations=tolerance)
    return float((edges & near).sum() / max(edges.sum(), 1))


def numpy_usurf(grey, cy, cx, scale):
    """U-SURF with numpy only (separable area resampling as batched matrix products)."""
    h, w = grey.shape
    n = len(cy)
    lo_y, lo_x = cy - 10.5 * scale, cx - 10.5 * scale
    sy, sx = np.floor(lo_y).astype(int), np.floor(lo_x).astype(int)
    k_need = np.ceil(PATCH * scale).astype(int) + 2
    bucket = 4 * np.ceil(k_need / 4).astype(int)
    p = np.empty((n, PATCH, PATCH), np.float32)

    def overlap(lo, s, start, k):
        edges = lo[:, None] + s[:, None] * np.arange(PATCH + 1)
        a, b = edges[:, :-1, None], edges[:, 1:, None]
        r = start[:, None, None] + np.arange(k)
        return (np.clip(np.minimum(b, r + 1) - np.maximum(a, r), 0, None) / s[:, None, None]).astype(np.float32)

    for k in np.unique(bucket):
        sel = np.flatnonzero(bucket == k)
        rows = np.clip(sy[sel, None] + np.arange(k), 0, h - 1)
        cols = np.clip(sx[sel, None] + np.arange(k), 0, w - 1)
        block = grey[rows[:, :, None], cols[:, None, :]]
        p[sel] = overlap(lo_y[sel], scale[sel], sy[sel], k) @ block @ \
            overlap(lo_x[sel], scale[sel], sx[sel], k).transpose(0, 2, 1)
    g = _G.astype(np.float32)
    dx = (p[:, :-1, 1:] - p[:, :-1, :-1] + p[:, 1:, 1:] - p[:, 1:, :-1]) * g
    dy = (p[:, 1:, :-1] - p[:, :-1, :-1] + p[:, 1:, 1:] - p[:, :-1, 1:]) * g
    cells = lambda x: x.reshape(n, 4, 5, 4, 5).sum(axis=(2, 4))
    parts = []
    for v, cond in ((dx, dy >= 0), (dy, dx >= 0)):
        parts += [cells(np.where(cond, v, 0)), cells(np.where(cond, np.abs(v), 0)),
                  cells(np.where(cond, 0, v)), cells(np.where(cond, 0, np.abs(v)))]
    desc = np.stack(parts, -1).reshape(n, 128)
    return desc / (np.linalg.norm(desc, axis=1, keepdims=True) + 1e-7)


def median_ms(fn, frames):
    times = []
    for f in frames:
        t = time.perf_counter()
        fn(f)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="data home (default: $SPACP_DATA)")
    parser.add_argument("--frames", type=int, default=6)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    data = load_nordland("nordland_854x480", data_home=args.data)
    frames = [data[c][i] for i in range(0, data.n_frames, max(1, data.n_frames // args.frames))
              for c in data.conditions][: 2 * args.frames]
    segment(frames[0], 500)  # compile the kernels once
    SuperpixelDescriptor().transform(segment(frames[0], 500))

    print(f"{len(frames)} frames of 854x480, one core; times are medians per image\n")
    print("| backend | requested | actual (min-max) | boundary recall | segmentation ms | vs skimage |")
    print("|---|---|---|---|---|---|")
    segs = {}
    with threadpool_limits(1):
        for k in (1000, 2500):
            rows = {}
            for backend in BACKENDS:
                out = []
                ms = median_ms(lambda f: out.append(segment(f, k, backend=backend)), frames)
                counts = [s.n_segments for s in out]
                recall = statistics.mean(boundary_recall(f, s.labels) for f, s in zip(frames, out))
                rows[backend] = (counts, recall, ms)
                if backend == "spacp":
                    segs[k] = out
            base = rows["skimage"][2]
            for backend, (counts, recall, ms) in rows.items():
                print(f"| {backend} | {k} | {int(np.median(counts))} ({min(counts)}-{max(counts)}) | "
                      f"{recall:.3f} | {ms:.0f} | {ms / base:.2f} |")

        print("\n| descriptors | requested | ms per image | vs numpy U-SURF |")
        print("|---|---|---|---|")
        desc = SuperpixelDescriptor()
        for k in (1000, 2500):
            full = median_ms(desc.transform, segs[k])
            tex_only = median_ms(SuperpixelDescriptor(color_bins=None, include_y=False).transform, segs[k])

            def numpy_version(s):
                grey = cv2.cvtColor(to_float_rgb(s.image), cv2.COLOR_RGB2GRAY) * 255
                numpy_usurf(grey, s.centroid[:, 0] + 0.5, s.centroid[:, 1] + 0.5, surf_scale(s))

            alt = median_ms(numpy_version, segs[k])
            print(f"| all 159 dims (spacp) | {k} | {full:.0f} | - |")
            print(f"| U-SURF only (spacp, numba) | {k} | {tex_only:.0f} | {tex_only / alt:.2f} |")
            print(f"| U-SURF only (numpy alternative) | {k} | {alt:.0f} | 1.00 |")
            seg_ms = median_ms(lambda f: segment(f, k), frames)
            both = median_ms(lambda f: desc.transform(segment(f, k)), frames)
            print(f"| segmentation + descriptors (spacp) | {k} | {both:.0f} (segmentation alone {seg_ms:.0f}) | - |")


if __name__ == "__main__":
    main()
