"""compare: the comparison layer and the command-line interface of dtrs.

It imports cases and the solvers; nothing imports it.
"""
