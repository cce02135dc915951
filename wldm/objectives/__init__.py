"""Losses as ``torchrl.objectives.LossModule``s: WL-DM and the baselines."""

from wldm.objectives.losses import VideoBCLoss, ViPLoss, WLDMLoss, gaussian_kl
from wldm.objectives.schedules import Constant, Delayed, Linear, Schedule, as_schedule

__all__ = ["Constant", "Delayed", "Linear", "Schedule", "VideoBCLoss", "ViPLoss", "WLDMLoss", "as_schedule", "gaussian_kl"]
