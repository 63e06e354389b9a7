"""``dshaft validate``: every physical law against an independent reference.

``case`` holds the records (``Case``, ``make_case``, ``Producer``), ``registry``
where the producers come from (the core's and installed packages' entry points),
``reference`` the analytic solutions (shared with the bench), ``mechanics``,
``contacts`` and ``thermal`` the core's cases, ``plots`` their figures, ``cli`` the
command.
"""
