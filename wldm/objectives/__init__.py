"""Losses as ``torchrl.objectives.LossModule``s: WL-DM and the baselines."""

from wldm.objectives.losses import VideoBCLoss, WLDMLoss, gaussian_kl
from wldm.objectives.schedules import Constant, Delayed, Linear, Schedule, as_schedule
from wldm.objectives.vip import ViPLoss

__all__ = ["Constant", "Delayed", "Linear", "Schedule", "VideoBCLoss", "ViPLoss", "WLDMLoss", "as_schedule", "gaussian_kl"]
