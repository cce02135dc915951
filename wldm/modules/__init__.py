"""TensorDict modules: tokenizers, trunks (gpt, dt, vima, vip), heads, policy assembly."""

from wldm.modules.encoder import VideoStateEncoder
from wldm.modules.heads import BeTHead, GaussianHead, SkillHead, focal_loss
from wldm.modules.policy import PolicyConfig, PolicyParts, VideoConditionedPolicy, make_policy
from wldm.modules.trunks import TRUNKS, make_trunk, register_trunk

__all__ = [
    "TRUNKS",
    "BeTHead",
    "GaussianHead",
    "PolicyConfig",
    "PolicyParts",
    "SkillHead",
    "VideoConditionedPolicy",
    "VideoStateEncoder",
    "focal_loss",
    "make_policy",
    "make_trunk",
    "register_trunk",
]
