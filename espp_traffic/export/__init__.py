"""Exports of a run for other tools: a SUMO replay bundle, an OpenSCENARIO scenario.

* :mod:`espp_traffic.export.sumo_bundle`: network, vTypes, FCD and a
  ``replay.sumocfg`` that ``sumo``/``sumo-gui`` play back (``docs/sumo.md``);
* :mod:`espp_traffic.export.xosc`: an OpenSCENARIO 1.x file with an OpenDRIVE
  road in which every vehicle of the trace follows its recorded trajectory.
"""
