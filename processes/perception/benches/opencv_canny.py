#!/usr/bin/env python3
"""OpenCV Canny reference for the `canny_vs_opencv` bench of the regrasp `perception` crate.

Loads a grey PNG, runs cv2.Canny(img, low, high, apertureSize=3, L2gradient) `--repeat` times
after one warm-up with `--threads` OpenCV threads (timing each call with time.perf_counter_ns),
writes the last edge map as PNG (`--out`) and prints one JSON object on stdout:
{"median_ms": ..., "min_ms": ..., "times_ms": [...], "threads": N, "cv2": version, ...}.
Exit code 2 when cv2/numpy are missing (with the pip command on stderr).
"""
import argparse
import json
import statistics
import sys
import time

try:
    import cv2
    import numpy as np  # noqa: F401  (cv2 images are numpy arrays)
except ImportError as e:  # pragma: no cover
    print(f"opencv_canny.py: {e}; install with: pip install opencv-python-headless numpy", file=sys.stderr)
    sys.exit(2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--image", required=True, help="8-bit grey PNG")
    ap.add_argument("--low", type=float, required=True)
    ap.add_argument("--high", type=float, required=True)
    ap.add_argument("--l2", action="store_true", help="L2gradient=True")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=100)
    ap.add_argument("--out", help="PNG output of the edge map")
    a = ap.parse_args()

    img = cv2.imread(a.image, cv2.IMREAD_GRAYSCALE)
    if img is None:
        print(f"opencv_canny.py: cannot read {a.image}", file=sys.stderr)
        sys.exit(1)
    img = np.ascontiguousarray(img)
    cv2.setNumThreads(a.threads)
    edges = cv2.Canny(img, a.low, a.high, apertureSize=3, L2gradient=a.l2)  # warm-up
    times = []
    for _ in range(max(1, a.repeat)):
        t = time.perf_counter_ns()
        edges = cv2.Canny(img, a.low, a.high, apertureSize=3, L2gradient=a.l2)
        times.append((time.perf_counter_ns() - t) / 1e6)
    if a.out:
        cv2.imwrite(a.out, edges)
    print(json.dumps({
        "median_ms": statistics.median(times), "min_ms": min(times), "times_ms": times,
        "threads": a.threads, "getNumThreads": cv2.getNumThreads(), "cv2": cv2.__version__,
        "width": int(img.shape[1]), "height": int(img.shape[0]),
        "params": {"low": a.low, "high": a.high, "L2gradient": a.l2, "apertureSize": 3},
    }))


if __name__ == "__main__":
    main()
