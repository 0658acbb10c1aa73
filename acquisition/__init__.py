"""Cameras, recordings and the synthetic striped-rod camera.

Everything that touches cameras and frame files. Imports ``fitting`` only.
"""

__all__: list[str] = []
