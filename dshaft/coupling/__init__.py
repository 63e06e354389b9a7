"""Curing stress: the thermal model's fields drive the bonded lattice (issue 13).

``laws``: strength and stiffness growth, creep, shrinkage; ``statics``: the
quasi-static increments (matrix-free CG); ``curing``: the scene's config and its
coupled interval; ``run``: ``dshaft.run``'s driver and the traced history for
gradients; ``summary``: what a run records.
"""
