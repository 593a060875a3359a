"""ATLAS's P and C inputs from real egocentric video (optional extra `vision`: `transformers`).

* `SegmentationAdapter`: Mask2Former semantic segmentation, its labels mapped onto xrdt's seven
  classes (`xrdt.data.segmentation`: floor 0, wall 1, obstacle 2, person 3, door 4, ceiling 5,
  robot 6) by name (ADE20K / COCO-stuff style names: "floor", "road", "wall", "person", "door",
  "ceiling", "sky", "robot", ...; anything else is an obstacle); person boxes from the connected
  person regions.
* `PoseAdapter`: ViTPose (top-down) 17 COCO keypoints of the people in those boxes.
* `video_to_streams`: a recorded session's video topic → a copy of the session with
  `/headset/segmentation` and `/headset/keypoints` added (`xrdt features`).

Weights are loaded from local folders given by the user (`from_pretrained(path)`, with
`local_files_only=True`): nothing is downloaded at run time. Models can also be passed in
directly (the tests use tiny randomly initialised configurations).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from xrdt.data.segmentation import CEILING, DOOR, FLOOR, OBSTACLE, PERSON, ROBOT, WALL

_NAMES = {
    FLOOR: ("floor", "road", "sidewalk", "ground", "rug", "carpet", "path", "grass", "pavement"),
    WALL: ("wall", "building", "fence", "column", "pillar", "railing"),
    PERSON: ("person", "people", "pedestrian"),
    DOOR: ("door", "gate"),
    CEILING: ("ceiling", "sky", "roof"),
    ROBOT: ("robot",),
}


def _require_transformers() -> Any:
    try:
        import transformers
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            "the vision adapters need the optional extra: pip install 'xrdt[vision]'"
        ) from exc
    return transformers


def label_map(id2label: dict[int, str]) -> np.ndarray:
    """(num_labels,) xrdt class of each model label, by name (see the module docstring)."""
    out = np.full(max(id2label) + 1 if id2label else 1, OBSTACLE, np.uint8)
    for i, name in id2label.items():
        low = name.lower()
        for cls, words in _NAMES.items():
            if any(w in low for w in words):
                out[int(i)] = cls
                break
    return out


def person_boxes(seg: np.ndarray, min_pixels: int = 20) -> list[tuple[float, float, float, float]]:
    """COCO boxes (x, y, w, h) of the connected person regions of an xrdt class map."""
    from scipy import ndimage

    lab, _ = ndimage.label(seg == PERSON)
    boxes = []
    for k, sl in enumerate(ndimage.find_objects(lab), start=1):
        if sl is None or (lab[sl] == k).sum() < min_pixels:
            continue
        ys, xs = sl
        boxes.append(
            (float(xs.start), float(ys.start), float(xs.stop - xs.start), float(ys.stop - ys.start))
        )
    return boxes


def _load_local(model_class: str, path: str | Path, what: str) -> tuple[Any, Any]:
    """A transformers model and its image processor from a local folder (never downloads)."""
    tf = _require_transformers()
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"no {what} weights folder at {path}")
    model = getattr(tf, model_class).from_pretrained(path, local_files_only=True)
    return model, tf.AutoImageProcessor.from_pretrained(path, local_files_only=True)


def _check_image(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise ValueError(f"image must be an (H, W, 3) uint8 RGB array, got {a.shape} {a.dtype}")
    return a


class SegmentationAdapter:
    """Mask2Former → xrdt class map (H, W) uint8 at the image's size."""

    def __init__(self, model: Any, processor: Any, device: str = "cpu") -> None:
        self.model = model.to(device).eval()
        self.processor = processor
        self.device = device
        self.classes = label_map(dict(model.config.id2label))

    @classmethod
    def from_pretrained(cls, path: str | Path, device: str = "cpu") -> SegmentationAdapter:
        return cls(*_load_local("Mask2FormerForUniversalSegmentation", path, "Mask2Former"), device)

    @torch.no_grad()
    def __call__(self, image: np.ndarray) -> np.ndarray:
        img = _check_image(image)
        inputs = self.processor(images=img, return_tensors="pt").to(self.device)
        out = self.model(**inputs)
        sem = self.processor.post_process_semantic_segmentation(out, target_sizes=[img.shape[:2]])[
            0
        ]
        ids = sem.cpu().numpy().astype(int)
        return self.classes[np.clip(ids, 0, len(self.classes) - 1)]


class PoseAdapter:
    """ViTPose → (M, 17, 2) keypoints (pixels) and (M, 17) scores for M person boxes."""

    def __init__(self, model: Any, processor: Any, device: str = "cpu") -> None:
        self.model = model.to(device).eval()
        self.processor = processor
        self.device = device

    @classmethod
    def from_pretrained(cls, path: str | Path, device: str = "cpu") -> PoseAdapter:
        return cls(*_load_local("VitPoseForPoseEstimation", path, "ViTPose"), device)

    @torch.no_grad()
    def __call__(
        self, image: np.ndarray, boxes: list[tuple[float, float, float, float]]
    ) -> tuple[np.ndarray, np.ndarray]:
        img = _check_image(image)
        if not boxes:
            return np.zeros((0, 17, 2)), np.zeros((0, 17))
        b = [[list(map(float, x)) for x in boxes]]
        inputs = self.processor(img, boxes=b, return_tensors="pt").to(self.device)
        out = self.model(**inputs)
        res = self.processor.post_process_pose_estimation(out, boxes=b)[0]
        kp = np.stack([r["keypoints"].cpu().numpy() for r in res]).astype(np.float64)
        sc = np.stack([r["scores"].cpu().numpy() for r in res]).astype(np.float64)
        return kp[:, :17], sc[:, :17]


def video_to_streams(
    session: str | Path,
    out: str | Path,
    segmenter: Callable[[np.ndarray], np.ndarray],
    pose: Callable[[np.ndarray, list], tuple[np.ndarray, np.ndarray]] | None,
    video_topic: str = "/headset/video",
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, int]:
    """Copy `session` to `out` with /headset/segmentation and /headset/keypoints computed from
    every frame of `video_topic` (stamps kept). Existing streams of those names are replaced."""
    from xrdt.data.recording import Frame, SessionWriter, read_session
    from xrdt.data.schema import Keypoints2D, PersonKeypoints, SessionMetadata

    s = read_session(session)
    frames = s.frames.get(video_topic, [])
    if not frames:
        raise ValueError(f"{session} has no frames on {video_topic}")
    replaced = {"/headset/segmentation", "/headset/keypoints"}
    n_people = 0
    meta = s.metadata or SessionMetadata(session_id=Path(session).stem)
    with SessionWriter(out, meta) as w:
        for topic, msgs in s.messages.items():
            if topic in replaced:
                continue
            for m in msgs:
                w.write(topic, m)
        for topic, fr in s.frames.items():
            if topic in replaced:
                continue
            for f in fr:
                w.write_frame(topic, f)
        for k, f in enumerate(frames):
            seg = segmenter(f.data)
            w.write_frame("/headset/segmentation", Frame(f.stamp, f.receive_stamp, seg))
            people = []
            if pose is not None:
                kp, sc = pose(f.data, person_boxes(seg))
                for j in range(len(kp)):
                    people.append(
                        PersonKeypoints(
                            track_id=j + 1,
                            keypoints=[(float(a), float(b)) for a, b in kp[j]],
                            scores=[float(np.clip(x, 0, 1)) for x in sc[j]],
                        )
                    )
                n_people += len(people)
            w.write(
                "/headset/keypoints",
                Keypoints2D(stamp=f.stamp, receive_stamp=f.receive_stamp, people=people),
            )
            if progress:
                progress(k + 1, len(frames))
    return {"frames": len(frames), "people": n_people}
