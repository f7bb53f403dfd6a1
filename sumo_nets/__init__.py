"""The SUMO networks shipped with espp-traffic (package data; see espp_traffic.sim.network)."""
