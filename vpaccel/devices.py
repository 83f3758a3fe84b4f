"""Devices and arrays: quiet Warp start-up, ``device=`` resolution, numpy <-> Warp.

Every public op of vpaccel takes ``device=None``:

* ``None``: where the input lives for a Warp array; for a numpy array the default device,
  which is ``$VPACCEL_DEVICE`` if set, else ``"cuda:0"`` when CUDA is present, else ``"cpu"``.
* ``"cpu"``: Warp's CPU backend (one core per launch; for tests and for CUDA-less checks).
* ``"cuda"`` / ``"cuda:N"``: that CUDA device; asking for one where there is none raises
  :class:`DeviceError` (a ``ValueError``).

numpy in gives numpy out; Warp arrays in give Warp arrays out, on their device.

Warp is imported and initialised on first need, never at ``import vpaccel``: whether
CUDA is present is first asked of the CUDA driver itself (``libcuda``, through ctypes),
so that a machine without a GPU never loads Warp for a question it can answer alone (and
never prints Warp's "CUDA driver not found" line for it).

The Warp kernel cache is Warp's default (``~/.cache/warp/<version>``) unless
``$VPACCEL_KERNEL_CACHE`` names another folder. A cache folder that cannot be written
falls back to a fresh temporary folder of the process (removed at exit), with a warning.
Warp's banner and module-load lines are not printed (log level WARNING).
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import shutil
import sys
import tempfile
import threading
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "DeviceError",
    "init",
    "resolve_device",
    "default_device",
    "default_device_choice",
    "cuda_devices",
    "is_warp_array",
    "cuda_driver_devices",
    "device_name",
    "HostMirror", "packed_arrays", "as_batch",
    "Io",
    "as_array",
]

_init_lock = threading.Lock()
_initialised = False

KERNEL_CACHE_ENV = "VPACCEL_KERNEL_CACHE"
DEVICE_ENV = "VPACCEL_DEVICE"


class DeviceError(ValueError):
    """A device was asked for that this machine does not have, or devices were mixed."""


def _writable_dir(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
        return True
    except OSError:
        return False


def _kernel_cache_dir(wp) -> str | None:
    """The kernel cache folder to give Warp: ``$VPACCEL_KERNEL_CACHE``, else Warp's own;
    a temporary folder (with a warning) when the chosen one cannot be written."""
    cache = os.environ.get(KERNEL_CACHE_ENV)
    chosen = os.path.abspath(os.path.expanduser(cache)) if cache else None
    probe = chosen or getattr(wp.config, "kernel_cache_dir", None) or os.environ.get("WARP_CACHE_PATH")
    if probe is None:
        try:  # Warp's default, ~/.cache/warp/<version>, computed as Warp does
            from warp._src.build import get_default_kernel_cache_dir  # type: ignore[attr-defined]

            probe = get_default_kernel_cache_dir()
        except Exception:  # pragma: no cover - other Warp versions
            probe = os.path.join(os.path.expanduser("~"), ".cache", "warp")
    if _writable_dir(probe):
        return chosen
    # A fresh folder of this process only (mode 0700): a fixed name in /tmp could be made
    # by another user first, and Warp loads compiled code from its cache. Removed at exit.
    fallback = tempfile.mkdtemp(prefix="vpaccel-warp-cache-")
    atexit.register(shutil.rmtree, fallback, ignore_errors=True)
    warnings.warn(f"Warp's kernel cache {probe!r} cannot be written; using {fallback!r} for this process "
                  f"(set ${KERNEL_CACHE_ENV} to a writable folder to keep compiled kernels)", RuntimeWarning,
                  stacklevel=3)
    return fallback


def _warp_running(wp) -> bool:
    """Whether Warp was initialised already (by the caller, before vpaccel): its kernel
    cache is then fixed, and changing ``wp.config.kernel_cache_dir`` afterwards would only
    send later kernels to the wrong folder."""
    try:
        from warp._src import context  # type: ignore[attr-defined]
    except ImportError:  # pragma: no cover - other Warp versions
        context = getattr(wp, "context", None)
    return getattr(context, "runtime", None) is not None


def init():
    """Import and initialise Warp once, quietly; return the ``warp`` module. Where the
    caller initialised Warp first, its settings (kernel cache, log level) are kept."""
    global _initialised
    if _initialised:
        return sys.modules["warp"]
    with _init_lock:
        import warp as wp

        if not _initialised:
            if not _warp_running(wp):  # (the caller's own wp.init() keeps its cache and its log level)
                wp.config.log_level = wp.LOG_WARNING
                wp.config.quiet = True  # older Warp releases read this instead of log_level
                cache = _kernel_cache_dir(wp)
                if cache:
                    wp.config.kernel_cache_dir = cache
            wp.init()
            _initialised = True
    return wp


_driver_count: int | None = None


def cuda_driver_devices() -> int:
    """How many CUDA devices the CUDA driver reports (0 without a driver), asked of
    ``libcuda`` directly: no Warp import, no output. Cached per process."""
    global _driver_count
    if _driver_count is None:
        count = 0
        for name in ("libcuda.so.1", "libcuda.so", "nvcuda.dll", "libcuda.dylib"):
            try:
                lib = ctypes.CDLL(name)
            except OSError:
                continue
            n = ctypes.c_int(0)
            try:
                if lib.cuInit(0) == 0 and lib.cuDeviceGetCount(ctypes.byref(n)) == 0:
                    count = int(n.value)
            except AttributeError:  # pragma: no cover - not a CUDA driver
                count = 0
            break
        _driver_count = count
    return _driver_count


def cuda_devices() -> list[str]:
    """Aliases of the CUDA devices present (``["cuda:0", ...]``), empty without CUDA.

    Without a CUDA driver this answers without importing Warp."""
    if not cuda_driver_devices():
        return []
    wp = init()
    if not wp.is_cuda_available():
        return []
    return [d.alias for d in wp.get_cuda_devices()]


def default_device() -> str:
    """The device used for host (numpy) input when ``device=None``: ``$VPACCEL_DEVICE``,
    else the first CUDA device when CUDA works, else ``"cpu"``."""
    return default_device_choice()[0]


def default_device_choice() -> tuple[str, str]:
    """``(device, why)``: what :func:`default_device` picks and the reason, in words (for
    ``vpaccel -v``): ``$VPACCEL_DEVICE``, CUDA working, no CUDA driver, or a driver whose
    devices Warp cannot use."""
    env = os.environ.get(DEVICE_ENV)
    if env:  # (its errors name the variable: the user gave no `device`)
        return _alias(env, f"`${DEVICE_ENV}`"), f"${DEVICE_ENV}={env}"
    n = cuda_driver_devices()
    if not n:
        return "cpu", "no CUDA driver or device on this machine"
    cuda = cuda_devices()
    if not cuda:
        return "cpu", f"the CUDA driver reports {n} device(s), but Warp cannot use CUDA"
    return cuda[0], f"CUDA works ({len(cuda)} device(s))"


def _check_device_arg(device: Any, label: str = "`device`") -> str:
    """The lower-case name of a device string; ``label`` names it in errors."""
    if not isinstance(device, str):
        raise TypeError(
            f"{label} must be None, 'cpu', 'cuda', 'cuda:N' or a warp Device; got {type(device).__name__}"
        )
    name = device.strip().lower()
    if name != "cpu" and name != "cuda" and not name.startswith("cuda:"):
        raise ValueError(f"{label} must be 'cpu', 'cuda' or 'cuda:N'; got {device!r}")
    return name


def _alias(device: str, label: str = "`device`") -> str:
    """The alias of a device string (``"cpu"``, ``"cuda:0"``, ...), checked against the
    CUDA devices present; no Warp import (nor its start-up lines) where there is no CUDA
    driver, so that asking for CUDA there fails with one line."""
    name = _check_device_arg(device, label)
    if name == "cpu":
        return name
    present = cuda_devices()
    if not present:
        raise DeviceError(f"{label}={device!r} asks for CUDA, but no CUDA device is present on this machine")
    if name == "cuda":
        return present[0]
    if name not in present:
        raise DeviceError(f"{label}={device!r} is not present; CUDA devices here: {', '.join(present)}")
    return name


def device_name(device: Any = None, *, like: Any = None) -> str:
    """The alias (``"cpu"``, ``"cuda:0"``, ...) that :func:`resolve_device` would give,
    without importing Warp where the answer is the CPU."""
    if device is None:
        if is_warp_array(like):
            return like.device.alias
        return default_device()
    device_type = _warp_attr("Device")
    if device_type is not None and isinstance(device, device_type):
        return device.alias
    return _alias(device)


def resolve_device(device: Any = None, *, like: Any = None):
    """Resolve a ``device=`` argument to a ``warp.Device``.

    Parameters
    ----------
    device : None, str or warp Device
        ``None`` means ``like``'s device when ``like`` is a Warp array, else
        :func:`default_device`.
    like : optional
        An input array whose device decides when ``device`` is None.

    Raises
    ------
    DeviceError
        For a CUDA device that is not present (checked before Warp starts).
    """
    if device is None and is_warp_array(like):
        return like.device
    device_type = _warp_attr("Device")
    if device_type is not None and isinstance(device, device_type):
        return device
    alias = default_device() if device is None else _alias(device)
    return init().get_device(alias)


def is_warp_array(x: Any) -> bool:
    """True for a ``warp.array``; never imports Warp (no Warp array exists before it is)."""
    if x is None or isinstance(x, np.ndarray):
        return False
    array_type = _warp_attr("array")
    return array_type is not None and isinstance(x, array_type)


def _warp_attr(name: str):
    """``warp.<name>`` if Warp is imported (by anyone) far enough to have it, else None.

    Not ``sys.modules["warp"].<name>``: while one thread imports Warp, the module is in
    ``sys.modules`` half made, and another thread's look-up would raise AttributeError (a
    first ``detect`` from four threads at once lost three frames that way). No Warp array
    or device exists before those names do, so None answers "not one of them" truly."""
    wp = sys.modules.get("warp")
    value = getattr(wp, name, None) if wp is not None else None
    return value if isinstance(value, type) else None


@dataclass
class Io:
    """How an op's input arrived, so that its output leaves the same way.

    ``Io.of(image, device)`` picks the device; ``io.put(a)`` gives a Warp array on it (zero
    copy for host numpy on the CPU device); ``io.out(arr)`` returns numpy for numpy input
    and the Warp array otherwise.
    """

    device: Any
    host: bool  # the input was numpy

    @classmethod
    def of(cls, x: Any, device: Any = None, name: str = "image") -> "Io":
        wp = init()
        dev = resolve_device(device, like=x)
        if is_warp_array(x):
            if x.device != dev:
                raise DeviceError(f"`{name}` lives on {x.device.alias} but `device` is {dev.alias}; move it first")
            return cls(dev, False)
        return cls(dev, True)

    def put(self, x: Any):
        """A Warp array of ``x`` on this device (no copy when that is possible)."""
        wp = init()
        if is_warp_array(x):
            return x
        return wp.array(x, dtype=_warp_scalar(x.dtype), device=self.device, copy=not self.device.is_cpu)

    def empty(self, shape, dtype):
        wp = init()
        return wp.empty(shape, dtype=_warp_scalar(np.dtype(dtype)), device=self.device)

    def out(self, arr):
        return arr.numpy() if self.host else arr


def _warp_scalar(dtype: np.dtype):
    wp = init()
    table = {
        np.dtype(np.uint8): wp.uint8,
        np.dtype(np.int32): wp.int32,
        np.dtype(np.uint32): wp.uint32,
        np.dtype(np.int64): wp.int64,
        np.dtype(np.float32): wp.float32,
        np.dtype(np.float64): wp.float64,
    }
    try:
        return table[np.dtype(dtype)]
    except KeyError:
        raise TypeError(f"no Warp scalar type for dtype {np.dtype(dtype)}") from None


def scan_storage(count: int, device) -> Any:
    """Temporary storage for exclusive int32 scans of up to ``count`` elements on ``device``,
    allocated once (a scan then allocates nothing, also inside a captured graph); None on
    the CPU (no storage needed) or with a Warp that does not take it."""
    wp = init()
    size = getattr(wp.utils, "array_scan_temp_storage_size", None)
    if size is None or device.is_cpu:
        return None
    return wp.empty(max(1, int(size(max(1, count), wp.int32, device))), dtype=wp.uint8, device=device)


def exclusive_scan(src, dst, storage=None) -> None:
    """``wp.utils.array_scan(src, dst, inclusive=False)`` with ``storage`` from :func:`scan_storage`."""
    wp = init()
    if storage is None:
        wp.utils.array_scan(src, dst, inclusive=False)
    else:
        wp.utils.array_scan(src, dst, inclusive=False, temp_storage=storage)


#: Held around Warp CPU launches of the kernels of modules with tile kernels (the device VP,
#: the device lines' merge) and replays of CPU graphs (which contain them): with several
#: threads in such a module at once the CPU backend corrupts its tile storage (segfaults and
#: "tile shared-memory allocation exceeds the 256 KiB arena" with 3-4 threads, 2026-12-15;
#: locking the tile launch alone was not enough). Reentrant: a captured CPU graph replays
#: under it. CUDA does not take it.
_CPU_TILE_LOCK = threading.RLock()


def cpu_tile_scope(device) -> Any:
    """A context that serialises Warp CPU launches of tile modules (see ``_CPU_TILE_LOCK``);
    nothing on CUDA."""
    return _CPU_TILE_LOCK if device.is_cpu else contextlib.nullcontext()


class CaptureGate:
    """Graph captures of one device, against the other threads' work on it. Warp's CPU
    capture is process-wide: a second capture meanwhile is refused, a CPU graph replay is
    refused, and another thread's Warp allocations corrupt its bookkeeping (glibc aborts
    and "APIC error" in a hostile run; Warp 1.20.1). A CUDA capture is its stream's, and
    the detectors capture on the device's stream: another thread's work queued there
    meanwhile would be captured, not run. So the detectors and the renderer hold their
    device's gate shared for each frame and while they allocate (side by side with each
    other), and a capture holds it alone (:meth:`exclusive`), setting its own thread's
    shared holds aside while it waits, so that two detectors capturing at once take turns
    instead of waiting on each other; a waiting capture holds new frames back (writer
    preference: a stream of frames in other threads cannot starve it)."""

    def __init__(self):
        self._cond = threading.Condition()
        self._readers = 0
        self._writer: int | None = None  # the capturing thread
        self._waiting = 0  # captures waiting: new frames wait behind them (no capture starves)
        self._mine = threading.local()

    def acquire_shared(self) -> None:
        me = threading.get_ident()
        with self._cond:
            depth = getattr(self._mine, "n", 0)
            while depth == 0 and (self._writer not in (None, me) or (self._waiting and self._writer is None)):
                self._cond.wait()
            self._readers += 1
            self._mine.n = depth + 1

    def release_shared(self) -> None:
        with self._cond:
            self._readers -= 1
            self._mine.n -= 1
            self._cond.notify_all()

    @contextlib.contextmanager
    def shared(self):
        self.acquire_shared()
        try:
            yield
        finally:
            self.release_shared()

    @contextlib.contextmanager
    def exclusive(self):
        me = threading.get_ident()
        with self._cond:
            mine = getattr(self._mine, "n", 0)
            self._readers -= mine
            self._waiting += 1
            try:
                while self._writer is not None or self._readers > 0:
                    self._cond.wait()
            except BaseException:  # (a Ctrl-C while waiting: the holds back, nothing captured)
                self._readers += mine
                self._cond.notify_all()
                raise
            finally:
                self._waiting -= 1
            self._writer = me
        try:
            yield
        finally:
            with self._cond:
                self._writer = None
                self._readers += mine
                self._cond.notify_all()


_gates: dict = {}
_gates_lock = threading.Lock()


def capture_gate(device) -> CaptureGate:
    """The :class:`CaptureGate` of ``device`` (a Warp device; one per device alias)."""
    with _gates_lock:
        return _gates.setdefault(str(getattr(device, "alias", device)), CaptureGate())


def capture_scope(device) -> Any:
    """A context for a graph capture on ``device``: its gate held alone."""
    return capture_gate(device).exclusive()


def work_scope(device) -> Any:
    """A context for a frame's Warp work on ``device`` outside a capture: its gate held
    shared (no other thread's capture on the device meanwhile)."""
    return capture_gate(device).shared()


def capture_launch(graph, device) -> None:
    """``wp.capture_launch``, one thread at a time for CPU graphs (see ``_CPU_TILE_LOCK``)."""
    with cpu_tile_scope(device):
        init().capture_launch(graph)


def packed_arrays(specs: dict, device, batch: int | None = None) -> tuple[Any, dict]:
    """Several device arrays as views of one zeroed allocation: ``specs`` maps a name to
    ``(shape, dtype)``; returns the owning uint8 array and the views by name. One copy then
    reads them all back (:class:`HostMirror` with ``packed=``), one memset zeroes them all:
    in a captured graph, one node instead of one per array. The views do not own memory:
    keep the owner as long as they are used.

    With ``batch=B`` each view is ``(B, *shape)``: frame b's arrays lie together in the
    b-th of B equal blocks of the owner (strided views), so that a frame's read-back is one
    contiguous block and the batch's is one copy."""
    wp = init()
    layout, size = {}, 0
    for name, (shape, dtype) in specs.items():
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        layout[name] = (size, shape, dtype)
        size += -(-int(np.prod(shape, dtype=np.int64)) * wp.types.type_size_in_bytes(dtype) // 16) * 16
    size = max(16, size)
    base = wp.zeros(size * (batch or 1), dtype=wp.uint8, device=device)
    return base, {name: _packed_view(base, off, shape, dtype, size, batch)
                  for name, (off, shape, dtype) in layout.items()}


def _packed_view(base: Any, offset: int, shape: tuple, dtype: Any, block: int, batch: int | None) -> Any:
    """The view of ``packed_arrays``: ``shape`` at byte ``offset`` of ``base`` (or of each of
    its ``batch`` blocks of ``block`` bytes, as a leading axis)."""
    wp = init()
    if batch is None:
        return wp.array(ptr=base.ptr + offset, dtype=dtype, shape=shape, device=base.device)
    item = wp.types.type_size_in_bytes(dtype)
    strides = [item]
    for n in reversed(shape[1:]):
        strides.insert(0, strides[0] * n)
    return wp.array(ptr=base.ptr + offset, dtype=dtype, shape=(batch, *shape), strides=(block, *strides),
                    device=base.device)


def as_batch(a: Any, ndim: int) -> Any:
    """``a`` with a leading batch axis: a view ``(1, *a.shape)`` of a per-frame Warp array of
    ``ndim`` dimensions, ``a`` itself when it has ``ndim + 1`` (a batch already). The kernels
    of the device chain take every per-frame array with a leading batch axis (frame ``b``
    of launch index ``b``); single frames are batches of one."""
    if not is_warp_array(a):
        raise TypeError(f"`a` must be a Warp array; got {type(a).__name__}")
    if isinstance(ndim, bool) or not isinstance(ndim, int) or not 1 <= ndim <= 3:
        raise TypeError(f"`ndim` must be 1, 2 or 3; got {ndim!r}")
    if a.ndim == ndim + 1:
        return a
    if a.ndim != ndim:
        raise ValueError(f"expected a {ndim}-d array or a batch of them ({ndim + 1}-d); got shape {tuple(a.shape)}")
    if a.is_contiguous:
        return a.reshape((1, *a.shape))
    return init().array(ptr=a.ptr, dtype=a.dtype, shape=(1, *a.shape), strides=(a.strides[0] * a.shape[0], *a.strides),
                        device=a.device)


class HostMirror:
    """Reads the first rows of named device arrays back to the host, many in one
    synchronisation: on CUDA through pinned host arrays allocated once (no per-frame
    allocation, asynchronous copies); on the CPU device the arrays are host memory already
    and the rows are copied out (the next frame overwrites them).

    Parameters
    ----------
    arrays : dict of name -> Warp array
        The device arrays that may be read back (all on one device).
    packed : (owner, dict of name -> view), optional
        Arrays of :func:`packed_arrays`: read back together by one copy of the owner.
    """

    def __init__(self, arrays: dict, *, packed: tuple | None = None):
        wp = init()
        owner, views = packed if packed is not None else (None, {})
        self.arrays = {**arrays, **views}
        self.device = next(iter(self.arrays.values())).device if self.arrays else None
        pinned = self.device is not None and not self.device.is_cpu
        self._owner = owner
        self._owner_host = wp.empty(owner.shape, dtype=wp.uint8, device="cpu", pinned=True) \
            if (pinned and owner is not None) else None
        self.host = {k: wp.empty(a.shape, dtype=a.dtype, device="cpu", pinned=True) if pinned else None
                     for k, a in arrays.items()}
        if self._owner_host is not None:  # the packed arrays' pinned twins: views of one pinned buffer
            self.host.update({k: wp.array(ptr=self._owner_host.ptr + (v.ptr - owner.ptr), dtype=v.dtype,
                                          shape=v.shape, strides=v.strides, device="cpu") for k, v in views.items()})
        else:
            self.host.update({k: None for k in views})
        # numpy views made once (a Warp slice or .numpy() per frame costs tens of microseconds)
        self._views = {k: (h if pinned else self.arrays[k]).numpy() for k, h in self.host.items()}
        self._row = {k: int(np.prod(a.shape[1:], dtype=np.int64)) for k, a in self.arrays.items()}
        self._packed = frozenset(views) if self._owner_host is not None else frozenset()
        #: An event that the next waiting :meth:`read` waits for instead of the whole device
        #: (then cleared): set by a batch graph, whose frames' read-backs are done when the
        #: graph is, while the device may already run the next chunk.
        self.event = None

    def fetch(self, *items: tuple[str, int]) -> list[np.ndarray]:
        """Host numpy copies of ``arrays[name][:n]`` for each ``(name, n)``."""
        self.queue(*items)
        return self.read(*items)

    def queue(self, *items: tuple[str, int]) -> None:
        """Start the copies of :meth:`fetch` without waiting (on CUDA, asynchronous copies
        into the pinned arrays, which a graph capture records; nothing on the CPU device)."""
        if self.device is not None and not self.device.is_cpu:
            wp = init()
            if any(k in self._packed for k, _ in items):  # all packed arrays: one copy
                wp.copy(self._owner_host, self._owner)
            for k, n in items:
                if n and k not in self._packed:
                    wp.copy(self.host[k], self.arrays[k], count=n * self._row[k])

    def read(self, *items: tuple[str, int], wait: bool = True, frame: int | None = None) -> list[np.ndarray]:
        """Wait for the device, then the host copies of what :meth:`queue` started
        (``wait=False``: the caller synchronised the device after the copies were queued,
        e.g. by reading another mirror whose copies were queued after these). ``frame``:
        arrays with a leading batch axis (``packed_arrays(batch=)``), frame ``frame``'s first
        rows."""
        if wait and self.device is not None and not self.device.is_cpu:
            event, self.event = self.event, None
            if event is not None:
                init().synchronize_event(event)
            else:
                init().synchronize_device(self.device)
        if frame is not None:
            return [self._views[k][frame][:n].copy() for k, n in items]
        return [self._views[k][:n].copy() for k, n in items]

    def read_frames(self, *items: tuple[str, int], frames: slice, wait: bool = True) -> list[np.ndarray]:
        """:meth:`read` of several frames of batched arrays at once: ``(len(frames), n, ...)``
        copies of the first ``n`` rows of each frame in ``frames``."""
        self.read(wait=wait)
        return [self._views[k][frames, :n].copy() for k, n in items]


def as_array(x: Any, name: str = "image") -> Any:
    """An image array as vpaccel takes it, without a copy where the library allows:
    numpy and Warp arrays as they are; a PyTorch tensor as numpy (CPU, ``Tensor.numpy``)
    or a Warp array sharing its memory (CUDA, ``warp.from_torch``); any other array with
    ``__dlpack__`` (CuPy, JAX, ...) as numpy (CPU, ``np.from_dlpack``) or Warp
    (``warp.from_dlpack``); one with only ``__cuda_array_interface__`` as a Warp alias on the current CUDA device.
    Anything else is returned unchanged (the checks then name what it is).

    Raises
    ------
    DeviceError
        For CUDA memory (DLPack or ``__cuda_array_interface__``) where CUDA does not work.
    TypeError
        For an object whose array protocol is malformed (a ``__dlpack_device__`` that is
        not ``(type, id)``, a ``__dlpack__`` that fails, a tensor-like object of a module
        named ``torch`` without ``detach``), naming ``name``.
    """
    if x is None or isinstance(x, np.ndarray) or is_warp_array(x):
        return x
    if type(x).__module__.split(".")[0] == "torch" and hasattr(x, "device"):
        return _from_torch(x, name)
    if hasattr(x, "__dlpack__") and hasattr(x, "__dlpack_device__"):
        return _from_dlpack(x, name)
    if hasattr(x, "__cuda_array_interface__"):  # no device id in the protocol: the current CUDA device
        cai = x.__cuda_array_interface__
        if not isinstance(cai, dict) or not {"shape", "typestr", "data"} <= set(cai):
            raise TypeError(f"`{name}`.__cuda_array_interface__ must be a dict with 'shape', 'typestr' and "
                            f"'data'; got {type(cai).__name__} {str(cai)[:60]}")
        _need_cuda(name, "__cuda_array_interface__")
        wp = init()
        return wp.array(x, device=wp.get_cuda_device(), copy=False)
    return x


def _need_cuda(name: str, what: str) -> None:
    """Raise :class:`DeviceError` when ``name``'s memory is CUDA memory and CUDA does not work."""
    if not cuda_devices():
        raise DeviceError(f"`{name}` is CUDA memory ({what}), but CUDA is not available on this machine "
                          "(pass a host array)")


def _from_torch(x: Any, name: str) -> Any:
    """A PyTorch tensor as numpy (CPU) or a Warp alias (CUDA)."""
    if not callable(getattr(x, "detach", None)) or not hasattr(getattr(x, "device", None), "type"):
        raise TypeError(f"`{name}` must be a numpy, Warp or PyTorch array; got a {type(x).__name__} of module "
                        f"{type(x).__module__!r} without torch.Tensor's `detach` and `device.type`")
    x = x.detach()
    if x.device.type == "cpu":
        return x.numpy()
    _need_cuda(name, f"a torch tensor on {x.device}")
    return init().from_torch(x)


def _from_dlpack(x: Any, name: str) -> Any:
    """A DLPack producer as numpy (host memory) or a Warp alias (CUDA)."""
    dev = x.__dlpack_device__()
    if (not isinstance(dev, tuple) or len(dev) != 2
            or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in dev)):
        raise TypeError(f"`{name}`.__dlpack_device__() must return (device_type, device_id) integers; "
                        f"got {type(dev).__name__} {str(dev)[:60]}")
    kind = int(dev[0])
    if kind not in (1, 2, 3, 13):  # kDLCPU, kDLCUDA, kDLCUDAHost, kDLCUDAManaged
        raise TypeError(f"`{name}` lives on DLPack device type {kind}; vpaccel takes host (1, 3) or "
                        "CUDA (2, 13) memory")
    try:
        if kind in (1, 3):
            return np.from_dlpack(x)
        _need_cuda(name, f"DLPack device {tuple(int(v) for v in dev)}")
        return init().from_dlpack(x)
    except DeviceError:
        raise
    except Exception as exc:  # noqa: BLE001 - the producer's own failure, named
        raise TypeError(f"`{name}` could not be read through DLPack: {type(exc).__name__}: {exc}") from exc
