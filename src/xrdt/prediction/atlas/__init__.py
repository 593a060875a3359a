"""ATLAS, the paper's multi-modal trajectory predictor (Sec. IV-C).

| module | holds |
|---|---|
| `model` | the network (encoders, CXA / TGXA fusion, KV-cached decoder), scene autoencoder, int8 |
| `config` | the training configuration (`xrdt train --config`) |
| `data` | windows of sessions or ETH/UCY as normalised tensors; preparing the splits |
| `train` | the training loop |
| `evaluate` | predicting, ADE/FDE, Σ_h(t), `xrdt eval --run` |
| `run` | the run artifact: files, checksum manifest, loading |
| `predictor` | `ATLASPredictor`, the planner's predictor fed by headsets |
| `onnxrt` | `OnnxATLAS`: the same rollout on ONNX Runtime (extra `onnx`), float32 or int8 |
| `vision` | Mask2Former / ViTPose adapters (extra `vision`), imported on its own |
"""

from xrdt.prediction.atlas.config import AutoencoderConfig, TrainConfig, load_train_config
from xrdt.prediction.atlas.model import (
    ABLATIONS,
    ATLAS,
    ATLASConfig,
    SceneAutoencoder,
    ablation_config,
    quantize_int8,
)
from xrdt.prediction.atlas.predictor import ATLASPredictor, EgoObservation
from xrdt.prediction.atlas.run import Run, load_run

__all__ = [
    "ABLATIONS",
    "ATLAS",
    "ATLASConfig",
    "ATLASPredictor",
    "AutoencoderConfig",
    "EgoObservation",
    "Run",
    "SceneAutoencoder",
    "TrainConfig",
    "ablation_config",
    "load_run",
    "load_train_config",
    "quantize_int8",
]
