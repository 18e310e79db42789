#!/usr/bin/env python3
"""OpenCV StereoSGBM reference for the `vs_opencv` bench of the regrasp `eval` crate.

Loads a rectified pair, runs cv2.StereoSGBM (MODE_SGBM_3WAY by default) `--repeat` times with
`--threads` OpenCV threads, writes the last left disparity as a Middlebury PFM (little-endian
float32, bottom row first, inf = invalid) and prints one JSON object on stdout:
{"median_ms": ..., "times_ms": [...], "threads": N, "cv2": version, "params": {...}}.
Exit code 2 when cv2/numpy are missing (with the pip command on stderr).
"""
import argparse
import json
import statistics
import sys
import time

try:
    import cv2
    import numpy as np
except ImportError as e:  # pragma: no cover
    print(f"opencv_sgbm.py: {e}; install with: pip install opencv-python-headless numpy", file=sys.stderr)
    sys.exit(2)


def write_pfm(path, disp):
    h, w = disp.shape
    data = np.where(np.isfinite(disp), disp, np.inf).astype("<f4")
    with open(path, "wb") as f:
        f.write(f"Pf\n{w} {h}\n-1.0\n".encode())
        f.write(np.flipud(data).tobytes())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--left", required=True)
    ap.add_argument("--right", required=True)
    ap.add_argument("--ndisp", type=int, required=True, help="numDisparities (multiple of 16)")
    ap.add_argument("--block", type=int, default=5)
    ap.add_argument("--p1", type=int, default=None, help="default 8*cn*block^2")
    ap.add_argument("--p2", type=int, default=None, help="default 32*cn*block^2")
    ap.add_argument("--mode", default="3way", choices=["3way", "sgbm", "hh", "hh4"])
    ap.add_argument("--uniqueness", type=int, default=10)
    ap.add_argument("--disp12", type=int, default=1)
    ap.add_argument("--speckle-window", type=int, default=100)
    ap.add_argument("--speckle-range", type=int, default=2)
    ap.add_argument("--prefilter-cap", type=int, default=63)
    ap.add_argument("--color", action="store_true", help="match RGB instead of gray")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--out", help="PFM output of the left disparity")
    a = ap.parse_args()

    flag = cv2.IMREAD_COLOR if a.color else cv2.IMREAD_GRAYSCALE
    left = cv2.imread(a.left, flag)
    right = cv2.imread(a.right, flag)
    if left is None or right is None:
        print(f"opencv_sgbm.py: cannot read {a.left if left is None else a.right}", file=sys.stderr)
        sys.exit(1)
    cn = 3 if a.color else 1
    p1 = a.p1 if a.p1 is not None else 8 * cn * a.block * a.block
    p2 = a.p2 if a.p2 is not None else 32 * cn * a.block * a.block
    mode = {"3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY, "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
            "hh": cv2.STEREO_SGBM_MODE_HH, "hh4": cv2.STEREO_SGBM_MODE_HH4}[a.mode]
    cv2.setNumThreads(a.threads)
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=a.ndisp, blockSize=a.block, P1=p1, P2=p2,
                                 disp12MaxDiff=a.disp12, preFilterCap=a.prefilter_cap,
                                 uniquenessRatio=a.uniqueness, speckleWindowSize=a.speckle_window,
                                 speckleRange=a.speckle_range, mode=mode)
    sgbm.compute(left, right)  # warm-up
    times = []
    disp = None
    for _ in range(max(1, a.repeat)):
        t = time.perf_counter()
        disp = sgbm.compute(left, right)
        times.append((time.perf_counter() - t) * 1e3)
    d = disp.astype(np.float32) / 16.0
    d[disp < 0] = np.inf  # invalid = minDisparity - 1 (scaled by 16)
    if a.out:
        write_pfm(a.out, d)
    print(json.dumps({
        "median_ms": statistics.median(times), "times_ms": times, "threads": a.threads,
        "cv2": cv2.__version__, "getNumThreads": cv2.getNumThreads(),
        "params": {"mode": a.mode, "block": a.block, "p1": p1, "p2": p2, "ndisp": a.ndisp,
                   "uniqueness": a.uniqueness, "disp12MaxDiff": a.disp12,
                   "speckleWindowSize": a.speckle_window, "speckleRange": a.speckle_range,
                   "preFilterCap": a.prefilter_cap, "color": a.color},
    }))


if __name__ == "__main__":
    main()
