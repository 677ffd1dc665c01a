"""fem: a scikit-fem plane-stress model of the dtrs layouts.

Matrix and diamond as linear elastic continua, zero-thickness cohesive
elements on every diamond/matrix boundary, a nonlocal crack-band damage model for the
matrix, the three pins as rigid cylinders in frictionless penalty contact.
Entry points in :mod:`fem.api`; physics in :mod:`fem.models`; docs/model-fem.md.
Units inside: mm, N, MPa (N/mm^2); forces per mm of out-of-plane thickness.
"""
