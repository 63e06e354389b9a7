"""``dshaft validate``: every physical law against an independent reference.

``case`` holds the record a case is, ``registry`` where the producers of cases come
from, ``mechanics``, ``contacts`` and ``thermal`` the core's cases, ``cli`` the
command.
"""
