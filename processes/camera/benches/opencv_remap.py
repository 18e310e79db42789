#!/usr/bin/env python3
"""OpenCV remap reference for the `rectify` bench of the regrasp `camera` crate.

Reads the stereo calibration (`--calib`, a cv2.FileStorage YAML with K1 D1 K2 D2 R1 R2 P1 P2:
the committed fixture rig, 640x480) and the raw test images the bench wrote into `--dir`
(`{left,right}_{rgb,grey}.u8`, `--width` x `--height`, rgb interleaved), builds the maps with
cv2.initUndistortRectifyMap (CV_32FC1) and their CV_16SC2 form with cv2.convertMaps, then times
with `--threads` OpenCV threads (time.perf_counter_ns, after one warm-up) `--repeat` runs of
"remap both eyes" (two cv2.remap calls, INTER_LINEAR, BORDER_CONSTANT 0) for each of rgb / grey
and 32F / 16S maps. With `--write` the outputs go to `--dir` as `cv_{eye}_{kind}_{maps}.u8`.
Prints one JSON object: {"times_ms": {"rgb_32f": [...], ...}, "init_ms": ..., "cv2": ...}.
Exit code 2 when cv2/numpy are missing (with the pip command on stderr).
"""
import argparse
import json
import os
import sys
import time

try:
    import cv2
    import numpy as np
except ImportError as e:  # pragma: no cover
    print(f"opencv_remap.py: {e}; install with: pip install opencv-python-headless numpy", file=sys.stderr)
    sys.exit(2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calib", required=True)
    ap.add_argument("--dir", required=True)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=100)
    ap.add_argument("--write", action="store_true")
    a = ap.parse_args()
    cv2.setNumThreads(a.threads)
    w, h = a.width, a.height

    fs = cv2.FileStorage(a.calib, cv2.FILE_STORAGE_READ)
    m = {k: fs.getNode(k).mat() for k in ("K1", "D1", "K2", "D2", "R1", "R2", "P1", "P2")}
    fs.release()
    t = time.perf_counter_ns()
    maps = {}
    for eye, i in (("left", "1"), ("right", "2")):
        mx, my = cv2.initUndistortRectifyMap(m["K" + i], m["D" + i], m["R" + i], m["P" + i][:, :3], (w, h), cv2.CV_32FC1)
        maps[(eye, "32f")] = (mx, my)
    init_32f = (time.perf_counter_ns() - t) / 1e6
    t = time.perf_counter_ns()
    for eye in ("left", "right"):
        maps[(eye, "16s")] = cv2.convertMaps(*maps[(eye, "32f")], cv2.CV_16SC2)
    convert = (time.perf_counter_ns() - t) / 1e6

    imgs = {}
    for eye in ("left", "right"):
        for kind, cn in (("rgb", 3), ("grey", 1)):
            raw = np.fromfile(os.path.join(a.dir, f"{eye}_{kind}.u8"), np.uint8)
            imgs[(eye, kind)] = raw.reshape((h, w, cn) if cn == 3 else (h, w))

    def both(kind, mt):
        return [cv2.remap(imgs[(eye, kind)], *maps[(eye, mt)], cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0) for eye in ("left", "right")]

    times = {}
    for kind in ("rgb", "grey"):
        for mt in ("32f", "16s"):
            out = both(kind, mt)  # warm-up
            ts = []
            for _ in range(max(1, a.repeat)):
                t = time.perf_counter_ns()
                out = both(kind, mt)
                ts.append((time.perf_counter_ns() - t) / 1e6)
            times[f"{kind}_{mt}"] = ts
            if a.write:
                for eye, o in zip(("left", "right"), out):
                    np.ascontiguousarray(o).tofile(os.path.join(a.dir, f"cv_{eye}_{kind}_{mt}.u8"))
    print(json.dumps({"times_ms": times, "init_ms": init_32f, "convert_maps_ms": convert,
                      "threads": a.threads, "getNumThreads": cv2.getNumThreads(), "cv2": cv2.__version__,
                      "width": w, "height": h}))


if __name__ == "__main__":
    main()
