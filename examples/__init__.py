"""The example batch specs, also the presets of ``espp-traffic batch`` (package data)."""
