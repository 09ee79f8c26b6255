"""Skin sources: where skin frames come from (simulated participant, recordings, live YARP/LSL)."""
from .base import SkinSource

__all__ = ["SkinSource"]
