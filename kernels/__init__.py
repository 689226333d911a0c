"""ISPH kernels: the particle state and every kernel of the step (Taichi).

Importing this package imports no Taichi; `kernels.solver` does.
"""
