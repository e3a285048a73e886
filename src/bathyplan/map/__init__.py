"""The bathymetric map: an online sparse variational GP with uncertain inputs (SVGP-UI)."""

from bathyplan.map.posterior import SparsePosterior
from bathyplan.map.svgp import MapConfig, OnlineMap, prediction_settings

__all__ = ["MapConfig", "OnlineMap", "SparsePosterior", "prediction_settings"]
