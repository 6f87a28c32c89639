"""Controllers: the adaptive OFT of the paper, its non-adaptive variant, and baselines."""

from .adaptive_oft import AdaptiveOFT, FixedModelOFT, OFTFeedback
from .base import Controller, OracleController, ReferenceSample
from .gains import TWO_LINK_PRESETS, OFTGains, two_link_preset

__all__ = ["AdaptiveOFT", "FixedModelOFT", "OFTFeedback", "Controller", "OracleController",
           "ReferenceSample", "OFTGains", "TWO_LINK_PRESETS", "two_link_preset"]
