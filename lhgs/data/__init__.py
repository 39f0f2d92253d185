"""Captures in the nerfstudio / NeRFCapture ``transforms.json`` format: reading, validation, writing."""

from lhgs.data.capture import Capture, Exposure, Frame, Intrinsics

__all__ = ["Capture", "Exposure", "Frame", "Intrinsics"]
