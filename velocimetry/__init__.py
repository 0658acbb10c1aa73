"""Stripe PIV: high-speed frames of a striped rod in, z(t), v(t), a(t) out.

Pure image math (numpy/scipy; cv2 only where much faster). Imports no other
project package.
"""

__all__: list[str] = []
