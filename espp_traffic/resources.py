"""The files shipped with espp-traffic, found with :mod:`importlib.resources`.

Two folders of data travel with the package:

* ``espp_traffic.sumo_nets``: the SUMO networks (plain-XML sources and the
  built ``.net.xml``; :mod:`espp_traffic.sim.network`);
* ``espp_traffic.examples``: the example batch specs, which are also the
  presets of ``espp-traffic batch`` (``paper``, ``traffic-study``, ...;
  :mod:`espp_traffic.batch.spec`).

In the source tree they are the top-level folders ``sumo_nets/`` and
``examples/``; ``pyproject.toml`` maps them into the package
(``[tool.setuptools.package-dir]``), so an editable install and a wheel find
them under the same names. Both are read only: whatever is built at run time
(a network with another shoulder width) goes to a cache folder
(:func:`espp_traffic.sim.network.cache_dir`), never into the installation.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

NETWORKS_PACKAGE = "espp_traffic.sumo_nets"
PRESETS_PACKAGE = "espp_traffic.examples"


class ResourceNotOnDiskError(RuntimeError):
    """A shipped folder is not a folder on disk (the package was imported from an archive).

    SUMO and netconvert read the networks by path, so espp-traffic must be
    installed as files (what ``pip install`` does), not imported from a zip.
    """


def package_folder(package: str) -> Path:
    """The folder on disk of a data package, e.g. :data:`NETWORKS_PACKAGE`.

    Raises
    ------
    ModuleNotFoundError
        The package is not installed.
    ResourceNotOnDiskError
        The package is imported from an archive, so its files have no path.
    """
    root = files(package)
    if not isinstance(root, Path):
        raise ResourceNotOnDiskError(
            f"{package}: the package's files are not on disk ({root!r}); "
            "install espp-traffic as files (pip install), not as an archive"
        )
    return root


def networks_dir() -> Path:
    """The folder of the SUMO networks (``sumo_nets/`` in the source tree)."""
    return package_folder(NETWORKS_PACKAGE)


def presets_dir() -> Path:
    """The folder of the example specs / presets (``examples/`` in the source tree)."""
    return package_folder(PRESETS_PACKAGE)
