"""``dshaft bench``: timed measurements of the simulator, one module per section.

``registry`` lists the sections (the core's and those packages declare through the
``dshaft.bench`` entry point group); ``cli.main`` runs them.
"""
