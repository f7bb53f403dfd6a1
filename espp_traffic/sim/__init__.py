"""The SUMO layer: networks, conversions and the co-simulation world (libsumo).

The only package of ``espp_traffic`` that talks to SUMO; libsumo itself is
imported when a :class:`SumoWorld` starts, not at import time.
"""

from espp_traffic.sim.network import Frame, build_network, network_path, road_from_network
from espp_traffic.sim.traffic import TrafficParams
from espp_traffic.sim.world import SumoWorld

__all__ = [
    "Frame",
    "SumoWorld",
    "TrafficParams",
    "build_network",
    "network_path",
    "road_from_network",
]
