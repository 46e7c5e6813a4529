"""Model layer: preprocessing, the sequential FCN, cached inference, the self-describing artifact."""
from __future__ import annotations

from pathlib import Path

from ..errors import ModelLoadError
from ..resources import find_resource

__all__ = ["DEFAULT_MODEL_NAME", "GENERALISATION_MODEL_NAME", "ARRANGEMENT_MODEL_NAME",
           "ARRANGEMENT_BASELINE_MODEL_NAME", "BASELINE_MODEL_NAME", "default_model_path"]

#: the default: the generalisation model, fine-tuned with real textures and adapted (cropweed adapt)
#: to the shipped real BoniRob frames (models/README.md)
DEFAULT_MODEL_NAME = "cropweed_bonirob_seq.pt"
#: the generalisation experiment's sequential model (synthetic only)
GENERALISATION_MODEL_NAME = "cropweed_bonn2016_seq.pt"
BASELINE_MODEL_NAME = "cropweed_bonn2016_baseline.pt"
ARRANGEMENT_MODEL_NAME = "cropweed_arrangement_seq.pt"
ARRANGEMENT_BASELINE_MODEL_NAME = "cropweed_arrangement_baseline.pt"


def default_model_path(name: str = DEFAULT_MODEL_NAME) -> Path:
    """The shipped model ``name`` (see :mod:`cropweed_ros.resources` for where it is looked for)."""
    return find_resource("models", name, ModelLoadError)
