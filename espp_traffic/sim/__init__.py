"""The SUMO layer: networks, conversions, the connection and the co-simulation world.

The only package of ``espp_traffic`` that talks to SUMO; libsumo (or TraCI)
itself is imported when a :class:`SumoConnection` starts, not at import time.
"""

from espp_traffic.sim.connection import SumoConnection
from espp_traffic.sim.network import Frame, build_network, network_path, road_from_network
from espp_traffic.sim.options import SumoOptions
from espp_traffic.sim.traffic import TrafficParams
from espp_traffic.sim.world import SumoWorld

__all__ = [
    "Frame",
    "SumoConnection",
    "SumoOptions",
    "SumoWorld",
    "TrafficParams",
    "build_network",
    "network_path",
    "road_from_network",
]
