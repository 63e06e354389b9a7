"""Contact laws: single-pair kernels lifted with vmap.

``bonds`` is the bonded visco-elastic law; ``LAWS`` maps each unbonded contact law's
name to its ``ContactLaw`` record (``dshaft.contacts.law``). A new law is one module
that builds a ``ContactLaw`` and one entry here.
"""

from dshaft.contacts import bonds, hertz, linear
from dshaft.contacts.law import ContactLaw

LAWS: dict[str, ContactLaw] = {law.name: law for law in (linear.LAW, hertz.LAW)}

__all__ = ["LAWS", "ContactLaw", "bonds"]
