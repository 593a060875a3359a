"""The optional vision adapters with tiny randomly initialised Mask2Former / ViTPose models."""

from __future__ import annotations

import numpy as np
import pytest

transformers = pytest.importorskip("transformers")

from xrdt.prediction.atlas.vision import (  # noqa: E402
    CEILING,
    DOOR,
    FLOOR,
    OBSTACLE,
    PERSON,
    WALL,
    PoseAdapter,
    SegmentationAdapter,
    label_map,
    person_boxes,
    video_to_streams,
)

LABELS = {0: "floor", 1: "wall", 2: "person", 3: "door", 4: "ceiling", 5: "chair"}


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    import torch

    torch.manual_seed(0)
    swin = transformers.SwinConfig(
        image_size=64,
        patch_size=4,
        embed_dim=16,
        depths=[1, 1, 1, 1],
        num_heads=[1, 1, 1, 1],
        window_size=2,
        out_features=["stage1", "stage2", "stage3", "stage4"],
    )
    m2f_cfg = transformers.Mask2FormerConfig(
        backbone_config=swin,
        feature_size=32,
        mask_feature_size=32,
        hidden_dim=32,
        encoder_feedforward_dim=32,
        dim_feedforward=32,
        encoder_layers=1,
        decoder_layers=2,
        num_attention_heads=2,
        num_queries=4,
        id2label=LABELS,
        label2id={v: k for k, v in LABELS.items()},
    )
    seg_model = transformers.Mask2FormerForUniversalSegmentation(m2f_cfg)
    seg_proc = transformers.Mask2FormerImageProcessor(
        size={"height": 64, "width": 64}, do_resize=True
    )
    bb = transformers.VitPoseBackboneConfig(
        image_size=[64, 48],
        patch_size=[16, 16],
        hidden_size=16,
        num_hidden_layers=1,
        num_attention_heads=2,
        out_indices=[1],
    )
    pose_model = transformers.VitPoseForPoseEstimation(
        transformers.VitPoseConfig(backbone_config=bb, num_labels=17)
    )
    pose_proc = transformers.VitPoseImageProcessor(size={"height": 64, "width": 48})
    root = tmp_path_factory.mktemp("vision")
    seg_model.save_pretrained(root / "m2f")
    seg_proc.save_pretrained(root / "m2f")
    pose_model.save_pretrained(root / "vitpose")
    pose_proc.save_pretrained(root / "vitpose")
    return root


def test_label_map_by_name():
    m = label_map(LABELS)
    assert list(m) == [FLOOR, WALL, PERSON, DOOR, CEILING, OBSTACLE]


def test_person_boxes_from_connected_regions():
    seg = np.zeros((40, 60), np.uint8)
    seg[5:25, 10:16] = PERSON
    seg[10:30, 40:48] = PERSON
    seg[0, 0] = PERSON  # too small
    boxes = person_boxes(seg)
    assert sorted(boxes) == [(10.0, 5.0, 6.0, 20.0), (40.0, 10.0, 8.0, 20.0)]


def test_adapters_load_local_weights_and_run(tiny_models):
    seg = SegmentationAdapter.from_pretrained(tiny_models / "m2f")
    pose = PoseAdapter.from_pretrained(tiny_models / "vitpose")
    img = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    s = seg(img)
    assert s.shape == (48, 64) and s.dtype == np.uint8 and s.max() <= CEILING
    kp, sc = pose(img, [(10, 5, 12, 30), (30, 8, 10, 25)])
    assert kp.shape == (2, 17, 2) and sc.shape == (2, 17)
    assert np.isfinite(kp).all()
    kp0, _ = pose(img, [])
    assert kp0.shape == (0, 17, 2)
    with pytest.raises(ValueError, match="uint8 RGB"):
        seg(np.zeros((48, 64)))
    with pytest.raises(FileNotFoundError, match="ViTPose"):
        PoseAdapter.from_pretrained(tiny_models / "missing")


def test_video_to_streams_writes_features(tiny_models, tmp_path):
    from xrdt.data.recording import Frame, SessionWriter, read_session
    from xrdt.data.schema import HeadsetPose, SessionMetadata
    from xrdt.data.sync import synchronise
    from xrdt.data.windows import make_windows

    src = tmp_path / "raw.mcap"
    rng = np.random.default_rng(1)
    with SessionWriter(src, SessionMetadata(session_id="raw")) as w:
        for k in range(8):
            t = 0.1 * k
            w.write(
                "/headset/pose",
                HeadsetPose(stamp=t, receive_stamp=t, x=t, y=0.0, z=1.6, yaw=0.0, pitch=0, roll=0),
            )
            img = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            w.write_frame("/headset/video", Frame(t, t, img))
    seg = SegmentationAdapter.from_pretrained(tiny_models / "m2f")
    pose = PoseAdapter.from_pretrained(tiny_models / "vitpose")
    out = tmp_path / "features.mcap"
    info = video_to_streams(src, out, seg, pose)
    assert info["frames"] == 8
    s = read_session(out)
    assert len(s.frames["/headset/segmentation"]) == 8
    assert len(s.messages["/headset/keypoints"]) == 8
    assert len(s.messages["/headset/pose"]) == 8 and len(s.frames["/headset/video"]) == 8
    ws = make_windows(synchronise(s), obs=3, pred=2, stride=1)
    assert len(ws) > 0 and (ws.C >= 0).all()
    with pytest.raises(ValueError, match="no frames"):
        video_to_streams(out, tmp_path / "x.mcap", seg, pose, video_topic="/nope")
