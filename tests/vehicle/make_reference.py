"""Regenerate ``data/derivatives_reference.json`` (run by hand after a deliberate
change of the plant's physics; the test then pins the new values)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from espp_traffic.vehicle.dynamics import PlantInput, derivatives
from espp_traffic.vehicle.params import vehicle_params

# (vehicle, mu, state X..DELTA, input) covering the regimes of the model
CASES = [
    ("sedan", 1.0, [0.0, 0.0, 0.0, 30.0, 0.0, 0.0, 87.2093, 87.2093, 0.0], [0.0, 0.0, 0.0, 0.0]),
    ("sedan", 1.0, [10.0, 2.0, 0.1, 25.0, 0.4, 0.15, 70.0, 72.0, 0.03], [0.5, 800.0, 300.0, 0.0]),
    ("sedan", 0.4, [5.0, -1.0, -0.2, 18.0, -1.2, -0.5, 40.0, 50.0, -0.2], [-1.0, 0.0, 0.0, 500.0]),
    ("suv", 0.8, [0.0, 0.0, 0.3, 3.1, 0.05, 0.02, 8.0, 9.5, 0.1], [0.0, 2000.0, 900.0, 0.0]),
    ("truck", 1.2, [0.0, 0.0, 0.0, 1.0, -0.1, 0.3, 0.0, 0.0, 0.45], [1.0, 5000.0, 2000.0, 0.0]),
    ("van", 0.6, [0.0, 0.0, 1.0, 40.0, 2.0, 0.4, 100.0, 120.0, -0.05], [0.0, 0.0, 0.0, 0.0]),
    ("pickup", 1.0, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.2], [0.0, 0.0, 0.0, 1500.0]),
]


def main() -> None:
    out = []
    for vehicle, mu, x, u in CASES:
        dx = derivatives(np.array(x), PlantInput(*u), vehicle_params(vehicle), mu)
        out.append({"vehicle": vehicle, "mu": mu, "x": x, "u": u, "dx": [float(v) for v in dx]})
    path = Path(__file__).parent / "data" / "derivatives_reference.json"
    path.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
