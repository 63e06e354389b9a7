"""dshaft's inverse problems: from measured wave records to defects, length and
wave speed, with credible intervals.

``load_record`` reads a record (CSV or a dshaft result file) into a ``Record``;
``sonic_echo.invert(record, shaft=ShaftPrior(...))`` inverts it and returns a
``Report``; ``profile.impedance_profile`` fits impedance against depth.
"""

from inverse import sonic_echo  # noqa: F401
from inverse.prior import ShaftPrior  # noqa: F401
from inverse.records import (  # noqa: F401
    Record,
    check_record,
    first_arrival,
    from_blows,
    from_sensors,
    load_record,
)
from inverse.report import Report, TipReport  # noqa: F401
from inverse.tip_records import TipRecord, load_tip  # noqa: F401
