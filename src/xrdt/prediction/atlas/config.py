"""Training configuration of ATLAS (`xrdt train --config`): the model, the scene autoencoder,
the optimiser, early stopping and the data."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from xrdt.config_files import load_config
from xrdt.data.segmentation import CLASSES
from xrdt.prediction.atlas.model import ATLASConfig


class AutoencoderConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    height: int = Field(48, ge=8, description="input size (maps are resized to it)")
    width: int = Field(64, ge=8)
    classes: int = Field(
        CLASSES, ge=2, description="segmentation classes (xrdt.data.segmentation: 7, robot last)"
    )
    epochs: int = Field(6, ge=1)
    frames_per_session: int = Field(200, ge=1, description="training frames sampled per session")
    batch_size: int = Field(128, ge=1)
    lr: float = Field(2e-3, gt=0)


class TrainConfig(BaseModel):
    """Training settings; `model` holds the architecture (paper defaults)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    model: ATLASConfig = Field(default_factory=ATLASConfig)
    autoencoder: AutoencoderConfig = Field(default_factory=AutoencoderConfig)
    data: Literal["auto", "sessions", "ethucy"] = Field(
        "auto", description="sessions: a folder of .mcap with splits.json; ethucy: the split tree"
    )
    ethucy_scene: str = Field("eth", description="left-out test scene for data = ethucy")
    epochs: int = Field(40, ge=1)
    batch_size: int = Field(64, ge=1)
    lr: float = Field(5e-4, gt=0, description="peak AdamW learning rate")
    weight_decay: float = Field(0.01, ge=0)
    warmup_fraction: float = Field(0.05, ge=0, lt=1, description="linear warm-up share of steps")
    min_lr_fraction: float = Field(0.02, ge=0, le=1, description="cosine floor / peak")
    loss: Literal["physical", "normalised", "l2"] = Field(
        "physical",
        description="physical: the paper's mean over t of ‖ĥ_t − h_t‖² in m and rad; normalised: "
        "the same on the normalised features (weights the noisy θ as much as the positions); "
        "l2: the mean over t of ‖ĥ_t − h_t‖ (not squared) in m and rad, i.e. ADE as the loss",
    )
    decoder_inputs: Literal["free", "teacher"] = Field(
        "free",
        description="free: the decoder is fed its own outputs while training, as at inference "
        "(ours; about 2.4× slower per step); teacher: teacher forcing — its loss kept falling "
        "while the rolled-out validation ADE rose (exposure bias), see README",
    )
    loss_weights: tuple[float, float, float] = Field(
        (1.0, 1.0, 1.0),
        description="weights of the x, y, θ terms of the loss (paper: equal; θ is the headset's "
        "yaw, which follows gaze saccades and is much noisier than the walking path)",
    )
    grad_clip: float = Field(1.0, gt=0, description="max gradient norm")
    patience: int = Field(6, ge=1, description="epochs without a better val ADE before stopping")
    min_delta: float = Field(1e-3, ge=0, description="improvement that counts, m")
    seed: int = 0
    stride: int = Field(5, ge=1, description="window stride on the training split, frames")
    eval_stride: int = Field(10, ge=1, description="window stride on val/test, frames")
    max_people: int = Field(8, ge=1)
    max_train_windows: int | None = Field(None, ge=1, description="subsample the training split")
    max_eval_windows: int | None = Field(None, ge=1, description="subsample val and test")
    eval_batch_size: int = Field(256, ge=1)
    device: str = "cpu"
    threads: int | None = Field(None, ge=1, description="torch CPU threads (None: default)")


def load_train_config(path: str | Path | None) -> TrainConfig:
    """A TrainConfig from a YAML, JSON or TOML file (None: defaults); errors name the fields."""
    if path is None:
        return TrainConfig()
    return load_config(path, TrainConfig, what="training config")


# ------------------------------------------------------------------------------------ data
