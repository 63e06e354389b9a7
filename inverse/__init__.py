"""dshaft's inverse problems: from measured wave records to defects, length and
wave speed, with credible intervals.

``load_record`` reads a record (CSV or a dshaft result file) into a ``Record``;
``sonic_echo.invert(record, shaft=ShaftPrior(...))`` inverts it and returns a
``Report``.
"""

from inverse.records import Record, load_record, from_blows, from_sensors, check_record, first_arrival  # noqa: F401
