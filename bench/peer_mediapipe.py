"""The side-by-side peer: MediaPipe Pose over a raw frame file, timed (bench helper, not a test).

Runs in its OWN interpreter, the peer venv (MediaPipe needs opencv-contrib-python, which clashes
with walkcap's headless OpenCV, so it never goes into walkcap's environment):

    python -m venv mpenv && mpenv/bin/pip install mediapipe==0.10.14   # or: pip install '.[bench]'
    mpenv/bin/python bench/peer_mediapipe.py FRAMES.rgb8 --size 640x360 [--boxes BOXES.json]

It imports only numpy and mediapipe (not walkcap). FRAMES.rgb8 is raw uint8 RGB, frame after
frame (H × W × 3 each): the bench writes the very frames the capture's stages read (walkcap's
decoder cache). MediaPipe Pose as a user would run it on a video: the legacy Solutions API,
`static_image_mode=False` (video mode: detector on the first frame, then landmark tracking
from the previous frame's pose), `model_complexity=1` (the wheel's `pose_landmark_full`),
smoothing on, no segmentation. Two passes, each with a fresh Pose object:
- `full`: every whole frame;
- `crop`: each frame cut to BOXES.json's box for it ([x0, y0, x1, y1] pixels, the walker's
  padded region from walkcap's masks), so the person fills more of the network's input.
Per pass: the seconds inside `process` (the crop included), the process CPU seconds over the same
calls (all of MediaPipe's threads), frames per second, and the fraction of frames where it
found a pose (a pass that finds nobody is not doing the work). Model loading is reported
separately. One JSON object on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _pass(frames, boxes, mp_pose) -> dict:
    t0 = time.perf_counter()
    pose = mp_pose.Pose(static_image_mode=False, model_complexity=1, smooth_landmarks=True,
                        enable_segmentation=False)
    load_s = time.perf_counter() - t0
    import numpy as np

    wall = cpu = 0.0
    found = 0
    for k in range(len(frames)):
        frame = frames[k]
        c0, t0 = time.process_time(), time.perf_counter()
        if boxes is not None:
            x0, y0, x1, y1 = boxes[k]
            frame = np.ascontiguousarray(frame[y0:y1, x0:x1])
        else:
            frame = np.ascontiguousarray(frame)
        result = pose.process(frame)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        found += result.pose_landmarks is not None
    pose.close()
    n = len(frames)
    return {"frames": n, "seconds": wall, "cpu_s": cpu, "fps": n / wall, "cpu_s_per_frame": cpu / n,
            "detected_fraction": found / n, "model_load_s": load_s}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("frames", help="raw uint8 RGB frames, H x W x 3 each")
    ap.add_argument("--size", required=True, help="WxH of the frames")
    ap.add_argument("--boxes", help="JSON list of [x0, y0, x1, y1] per frame: also run the crop pass")
    args = ap.parse_args(argv)

    import mediapipe as mp
    import numpy as np

    w, h = (int(v) for v in args.size.lower().split("x"))
    raw = np.memmap(args.frames, dtype=np.uint8, mode="r")
    frames = raw.reshape(-1, h, w, 3)
    # Read every frame once before timing so that neither pass pays for the page cache.
    frames = np.array(frames)
    out = {"mediapipe": mp.__version__, "numpy": np.__version__, "size": [w, h], "frames": len(frames),
           "affinity": sorted(os.sched_getaffinity(0)), "settings": {
               "api": "mediapipe.solutions.pose.Pose", "static_image_mode": False, "model_complexity": 1,
               "model": "pose_landmark_full", "smooth_landmarks": True, "enable_segmentation": False}}
    try:
        import cv2

        out["opencv"] = cv2.__version__
    except ImportError:
        pass
    out["full"] = _pass(frames, None, mp.solutions.pose)
    if args.boxes:
        with open(args.boxes) as fh:
            boxes = [tuple(int(v) for v in b) for b in json.load(fh)]
        if len(boxes) != len(frames):
            print(f"peer: {len(boxes)} boxes for {len(frames)} frames", file=sys.stderr)
            return 2
        out["crop"] = _pass(frames, boxes, mp.solutions.pose)
        out["crop"]["mean_box_px"] = [float(np.mean([b[2] - b[0] for b in boxes])),
                                      float(np.mean([b[3] - b[1] for b in boxes]))]
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
