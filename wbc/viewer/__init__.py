"""Visualisation: meshcat playback (static html / live) and matplotlib run plots."""

from .playback import LiveViewer, write_playback
from .plots import plot_run, plot_tracking

__all__ = ["write_playback", "LiveViewer", "plot_run", "plot_tracking"]
