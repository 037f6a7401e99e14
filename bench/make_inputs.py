"""Make the bench's real-clip inputs: the clip resized (or cropped) and cut or looped ping-pong.

    python bench/make_inputs.py SPEC.json

SPEC.json: a list of {"path": OUT.mp4, "size": [w, h], "frames": n}. The clip
(../shared/data/video/sports2d_demo.mp4, 1768×994, 16:9, 230 frames, 30 fps) is decoded once;
each size is made with cv2.INTER_AREA (a size of another aspect, e.g. 320×240, is a centre crop
of the clip to that aspect first: no stretching), kept as a raw file, and each output is
`frames` frames of it, cut, or played forwards, backwards, forwards, … (no frame repeated at a
turn) so that motion stays continuous, encoded H.264 through PyAV (pipeline.video.VideoWriter,
crf 18, preset veryfast).

bench_scale.py runs this as a child so that its own process stays small: Linux carries a
process's peak RSS over fork and exec into the child's ru_maxrss, so a large launcher would
show up in the children's figures.
"""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
CLIP = REPO.parent / "shared" / "data" / "video" / "sports2d_demo.mp4"


def _fit(frame, tw: int, th: int):
    import cv2

    h, w = frame.shape[:2]
    src = frame
    if abs(tw / th - w / h) > 0.01:  # another aspect: centre crop, no stretching
        cw = round(h * tw / th)
        if cw <= w:
            x0 = (w - cw) // 2
            src = frame[:, x0:x0 + cw]
        else:
            ch = round(w * th / tw)
            y0 = (h - ch) // 2
            src = frame[y0:y0 + ch]
    return cv2.resize(src, (tw, th), interpolation=cv2.INTER_AREA)


def make(spec: list[dict], workdir: Path) -> None:
    import numpy as np

    from pipeline.video import VideoWriter, iter_frames, probe_video

    fps = probe_video(CLIP).fps
    sizes = sorted({tuple(s["size"]) for s in spec})
    raws = {s: workdir / f"clip_{s[0]}x{s[1]}.rgb8" for s in sizes}
    with contextlib.ExitStack() as stack:
        handles = {s: stack.enter_context(open(p, "wb")) for s, p in raws.items()}
        for frame in iter_frames(CLIP):
            for (tw, th), fh in handles.items():
                fh.write(_fit(frame, tw, th).tobytes())
    for item in spec:
        w, h = item["size"]
        clip = np.memmap(raws[(w, h)], dtype=np.uint8, mode="r").reshape(-1, h, w, 3)
        n = len(clip)
        cycle = list(range(n)) + list(range(n - 2, 0, -1))
        with VideoWriter(item["path"], w, h, fps, crf=18, preset="veryfast") as vw:
            for k in range(int(item["frames"])):
                vw.write(np.ascontiguousarray(clip[cycle[k % len(cycle)]]))
        del clip
    for p in raws.values():
        p.unlink()


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    spec_path = Path(argv[0])
    make(json.loads(spec_path.read_text()), spec_path.parent)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
