"""The product of experts (eq. 9, 11, 20): the learned experts' model and training, and the ``poe`` predictor."""

from predictors.poe.model import (PoEModel, PoESettings, load_poe_settings, train, trial_training_data,
                                 trial_training_poses)
from predictors.poe.predictor import PoEPredictor

__all__ = ["PoEModel", "PoEPredictor", "PoESettings", "load_poe_settings", "train", "trial_training_data",
           "trial_training_poses"]
