"""wldm: video-conditioned robot policies with implicit skill discovery (WL-DM) on TorchRL."""

from wldm._gl import configure_gl as _configure_gl

_configure_gl()

__version__ = "0.1.0"
