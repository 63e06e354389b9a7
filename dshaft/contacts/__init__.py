"""Contact laws: single-pair kernels lifted with vmap.

``bonds`` holds the bonded visco-elastic law; ``LAWS`` maps each unbonded contact
law name to its module, which provides ``init_history(shape, dtype)`` and
``pair(params, geom, history, dt, friction, shear_on)``.
"""

from dshaft.contacts import hertz, linear

LAWS = {"linear": linear, "hertz": hertz}
