"""Force kernels (``stencil``; the generic bond law is ``dshaft.contacts.bonds``) and the
two state layouts the integrator runs on (``flat``: particle arrays; ``packed``: the
stencil's sub-lattice arrays)."""
