"""vpaccel: vanishing-point detection for corridor flight, on NVIDIA Warp (CPU and CUDA).

>>> import vpaccel
>>> vpaccel.to_gray  # doctest: +ELLIPSIS
<function to_gray at ...>
"""

from .devices import DeviceError, cuda_devices, default_device, resolve_device
from .imgproc import to_gray

__version__ = "0.1.0"

__all__ = [
    "DeviceError",
    "cuda_devices",
    "default_device",
    "resolve_device",
    "to_gray",
]
