"""Lyapunov-based control barrier function safety filter (Zhang & Hou, RA-L 2025), no ROS import."""
from . import clf, models
from .filter import FilterOutput, LyapunovCBFFilter
from .maps import MapError
from .margin import BoxMargin, safety_margin
from .world import CubeWorld

__all__ = ['models', 'clf', 'CubeWorld', 'LyapunovCBFFilter', 'FilterOutput', 'safety_margin',
           'BoxMargin', 'MapError']
