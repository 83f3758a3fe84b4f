"""Warp device code of vpaccel: ``@wp.kernel``/``@wp.func`` and weight constants only.

Installed as ``vpaccel.kernels`` (this folder is mapped there by ``pyproject.toml``); it
knows Warp and nothing else of the project. One file per kernel family, so that a kernel
that fails to compile breaks only its own family. Host wrappers, checks and device
handling live in ``vpaccel``.
"""
