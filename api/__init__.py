"""The REST job service: a thin FastAPI shell over :mod:`espp_traffic.batch`.

Nothing is created at import time: :func:`api.main.create_app` builds an app
from :class:`api.core.config.Settings`, and ``espp-traffic serve`` runs it.
"""
