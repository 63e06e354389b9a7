"""The core engine's validation cases (seed 5.5.4 and analytic checks).

Each producer returns ``make_case`` dicts; see ``dshaft.validate``.
"""

from __future__ import annotations

PRODUCERS = []
