"""Basler pylon backend (pypylon): live capture at a small region of interest.

pypylon is an optional extra (``pip install 'impactlab[pylon]'``); without it
`PylonCamera.open` raises `CameraUnavailable` (so ``"auto"`` moves on). The
region of interest, pixel format, exposure and frame rate are set on the
device (GenICam SFNC names, with the older ``...Abs`` names as fallback);
frames come back as the SDK delivers them (Mono8 -> uint8, Mono10/12/16 ->
uint16, unchanged).

Time: each grab result carries the camera's tick counter (latched at the
start of exposure) and a block id. Timestamps are ``(ticks - first ticks) /
tick frequency + exposure / 2`` (mid-exposure, integer ticks subtracted
before the one float division; frequency from ``GevTimestampTickFrequency``
on GigE cameras, 1 GHz, i.e. ns, on USB3 cameras), and frame ids are block
ids, so the base class's dropped-frame report sees both the counter's gaps
and the clock's. A camera whose ticks are all zero (pylon's emulator) gets
nominal timestamps ``frame_id / frame_rate_hz``.

Tested with pylon's camera emulator (environment variable ``PYLON_CAMEMU=n``
before devices are enumerated): `image_file` makes it play back a PNG/TIFF
or a directory of them (its ImageFilename feature) instead of its test
patterns. The emulator loads images as 8-bit: in Mono12 it delivers the
8-bit values times 16.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from ._camera import Camera, check_positive
from ._errors import CameraUnavailable

_PIXEL_FORMATS = {8: "Mono8", 10: "Mono10", 12: "Mono12", 16: "Mono16"}
_DEFAULT_TICK_HZ = 1_000_000_000  # USB3 Vision / ace 2: ns ticks
_EMULATOR_CLASS = "BaslerCamEmu"


def _pylon():
    try:
        with warnings.catch_warnings():
            # pypylon's SWIG modules warn (DeprecationWarning) on import; with
            # warnings turned into errors that import crashes the interpreter
            warnings.simplefilter("ignore")
            from pypylon import genicam, pylon
    except ImportError as error:
        raise CameraUnavailable(
            "pypylon is not installed: pip install 'impactlab[pylon]'"
        ) from error
    return pylon, genicam


def pylon_devices() -> list[dict]:
    """Connected pylon devices (model, serial, device class); [] without pypylon."""
    try:
        pylon, _ = _pylon()
    except CameraUnavailable:
        return []
    return [{"model": d.GetModelName(), "serial": d.GetSerialNumber(),
             "device_class": d.GetDeviceClass()}
            for d in pylon.TlFactory.GetInstance().EnumerateDevices()]


class PylonCamera(Camera):
    """A Basler camera through pypylon.

    Parameters
    ----------
    serial : str, optional
        Serial number of the camera; None: the first one found.
    frame_rate_hz : float, Hz, optional
        Acquisition frame rate (AcquisitionFrameRateEnable on).
    exposure_s : float, s, optional
    bit_depth : {8, 10, 12, 16}, optional
        Pixel format Mono8/Mono10/Mono12/Mono16.
    roi : (row_start, row_stop, col_start, col_stop), optional
        Region of interest, set on the sensor (Width, Height, OffsetX,
        OffsetY; each must respect the camera's increments).
    trigger_source : {None, "software", "hardware", "Line1", "Line2", ...}
        None: free run at `frame_rate_hz`. "software": every frame is
        triggered by the host (ExecuteSoftwareTrigger). A line name (or
        "hardware" = "Line1"): every frame waits for an edge on that input.
    image_file : str or os.PathLike, optional
        Emulator only: a PNG/TIFF or a directory of them, played back in
        name order instead of the test pattern.
    timeout_s : float, s
        Longest wait for one frame (default 5 s).
    cm_per_px, stripe_pitch_cm : float, optional
    sample : dict, optional
        ``meta["sample"]``.

    Raises
    ------
    CameraUnavailable
        On open: no pypylon, no device, or no device with that serial.
    ValueError
        On open/configure: a setting the camera refuses, naming it.
    """

    roi_in_hardware = True

    def __init__(self, serial: str | None = None, *, frame_rate_hz=None, exposure_s=None,
                 bit_depth=None, roi=None, trigger_source: str | None = None, image_file=None,
                 timeout_s: float = 5.0, cm_per_px=None, stripe_pitch_cm=None,
                 sample: dict | None = None):
        super().__init__()
        if serial is not None and not isinstance(serial, str):
            raise TypeError(f"`serial` must be a str, got {type(serial).__name__}")
        if trigger_source is not None and not isinstance(trigger_source, str):
            raise TypeError(f"`trigger_source` must be a str or None, got {trigger_source!r}")
        self.serial = serial or None
        self.source = f"pylon:{serial}" if serial else "pylon"
        self._settings = {"frame_rate_hz": frame_rate_hz, "exposure_s": exposure_s,
                          "bit_depth": bit_depth, "roi": roi}
        self.trigger_source = ("Line1" if trigger_source == "hardware" else trigger_source)
        self.image_file = None if image_file is None else os.fspath(image_file)
        self.timeout_s = check_positive("timeout_s", timeout_s, allow_none=False)
        self.cm_per_px = check_positive("cm_per_px", cm_per_px)
        self.stripe_pitch_cm = check_positive("stripe_pitch_cm", stripe_pitch_cm)
        self.sample = dict(sample or {})
        self._camera = None
        self._tick_hz = _DEFAULT_TICK_HZ
        self._first_tick = None
        self.device_info: dict = {}

    # life cycle -----------------------------------------------------------
    def _open(self) -> None:
        pylon, genicam = _pylon()
        factory = pylon.TlFactory.GetInstance()
        devices = list(factory.EnumerateDevices())
        if self.serial is not None:
            devices = [d for d in devices if d.GetSerialNumber() == self.serial]
        if not devices:
            raise CameraUnavailable(
                f"no pylon camera{' with serial ' + repr(self.serial) if self.serial else ''} "
                "found"
            )
        device = devices[0]
        try:
            self._camera = pylon.InstantCamera(factory.CreateDevice(device))
            self._camera.Open()
        except genicam.GenericException as error:
            raise CameraUnavailable(f"pylon camera {device.GetSerialNumber()} does not open: "
                                    f"{error}") from error
        self.device_info = {"make": "Basler", "model": device.GetModelName(),
                            "serial": device.GetSerialNumber(),
                            "device_class": device.GetDeviceClass()}
        self.source = f"pylon:{device.GetSerialNumber()}"
        if self._readable("GevTimestampTickFrequency"):
            self._tick_hz = int(self._node("GevTimestampTickFrequency").GetValue())
        if self.image_file is not None:
            if device.GetDeviceClass() != _EMULATOR_CLASS:
                raise ValueError("`image_file` is for pylon's camera emulator only, got a "
                                 f"{device.GetDeviceClass()} device")
            self._set("TestImageSelector", "Off")
            self._set("ImageFileMode", "On")
            self._set("ImageFilename", self.image_file)
        self._apply_trigger()
        self.configure(**{k: v for k, v in self._settings.items() if v is not None})
        self._read_back()

    def _close(self) -> None:
        camera, self._camera = self._camera, None
        if camera is not None:
            if camera.IsGrabbing():
                camera.StopGrabbing()
            camera.Close()

    # GenICam helpers --------------------------------------------------------
    def _node(self, name: str):
        return self._camera.GetNodeMap().GetNode(name)

    def _available(self, name: str) -> bool:
        _, genicam = _pylon()
        node = self._node(name)
        return node is not None and genicam.IsAvailable(node)

    def _readable(self, name: str) -> bool:
        _, genicam = _pylon()
        node = self._node(name)
        return node is not None and genicam.IsReadable(node)

    def _first(self, *names: str) -> str | None:
        return next((name for name in names if self._available(name)), None)

    def _set(self, name: str, value, argument: str | None = None) -> None:
        _, genicam = _pylon()
        node = self._node(name)
        if node is None or not genicam.IsWritable(node):
            raise ValueError(f"the camera has no writable {name} (for `{argument or name}`)")
        try:
            node.FromString(str(value)) if isinstance(value, str) else node.SetValue(value)
        except genicam.GenericException as error:
            raise ValueError(f"the camera refuses {name} = {value!r} (for "
                             f"`{argument or name}`): {error}") from error

    # configuration ------------------------------------------------------------
    def _configure(self) -> None:
        if self._camera is None:
            return
        if self._camera.IsGrabbing():
            self._camera.StopGrabbing()
        if self.bit_depth is not None:
            self._set("PixelFormat", _PIXEL_FORMATS[self.bit_depth], "bit_depth")
        if self.roi is not None:
            self._apply_roi(self.roi)
        if self.exposure_s is not None:
            name = self._first("ExposureTime", "ExposureTimeAbs")
            self._set(name or "ExposureTime", float(self.exposure_s) * 1e6, "exposure_s")
        if self.frame_rate_hz is not None:
            if self._available("AcquisitionFrameRateEnable"):
                self._set("AcquisitionFrameRateEnable", True, "frame_rate_hz")
            name = self._first("AcquisitionFrameRate", "AcquisitionFrameRateAbs")
            self._set(name or "AcquisitionFrameRate", float(self.frame_rate_hz), "frame_rate_hz")
        self._read_back()

    def _apply_roi(self, roi) -> None:
        r0, r1, c0, c1 = roi
        wanted = {"Width": c1 - c0, "Height": r1 - r0, "OffsetX": c0, "OffsetY": r0}
        for name in ("OffsetX", "OffsetY"):
            self._set(name, 0, "roi")
        for name in ("Width", "Height", "OffsetX", "OffsetY"):
            node = self._node(name)
            value = wanted[name]
            low, high, step = node.GetMin(), node.GetMax(), node.GetInc()
            if not low <= value <= high or (value - low) % step:
                raise ValueError(f"`roi` {tuple(roi)} needs {name} = {value}, but the camera "
                                 f"takes {low}..{high} in steps of {step}")
            self._set(name, value, "roi")

    def _apply_trigger(self) -> None:
        if self._available("TriggerSelector"):
            self._set("TriggerSelector", "FrameStart", "trigger_source")
        if self.trigger_source is None:
            self._set("TriggerMode", "Off", "trigger_source")
            return
        source = "Software" if self.trigger_source == "software" else self.trigger_source
        self._set("TriggerMode", "On", "trigger_source")
        self._set("TriggerSource", source, "trigger_source")

    def _read_back(self) -> None:
        """Camera values after the device rounded them."""
        name = self._first("ExposureTime", "ExposureTimeAbs")
        if name:
            self.exposure_s = float(self._node(name).GetValue()) * 1e-6
        name = self._first("ResultingFrameRate", "ResultingFrameRateAbs",
                           "AcquisitionFrameRate", "AcquisitionFrameRateAbs")
        if name and self.trigger_source is None:
            self.frame_rate_hz = float(self._node(name).GetValue())
        pixel_format = str(self._node("PixelFormat").ToString())
        self.bit_depth = {v: k for k, v in _PIXEL_FORMATS.items()}.get(pixel_format)
        self.device_info["pixel_format"] = pixel_format

    # grabbing -----------------------------------------------------------------
    def _start_recording(self) -> None:
        pylon, _ = _pylon()
        self._first_tick = None
        self._ticks_seen = False
        if not self._camera.IsGrabbing():
            self._camera.StartGrabbing(pylon.GrabStrategy_OneByOne)

    def _read_block(self, n: int):
        pylon, _ = _pylon()
        interval = 1.0 / self.frame_rate_hz if self.frame_rate_hz else 0.0
        timeout_ms = int(1000 * max(self.timeout_s, 5 * interval))
        frames, times, ids = [], [], []
        for _ in range(n):
            if self.trigger_source == "software":
                self._camera.WaitForFrameTriggerReady(timeout_ms,
                                                      pylon.TimeoutHandling_ThrowException)
                self._camera.ExecuteSoftwareTrigger()
            result = self._camera.RetrieveResult(timeout_ms, pylon.TimeoutHandling_Return)
            if result is None or not result.IsValid():
                break  # timed out: the recording ends here
            try:
                if not result.GrabSucceeded():
                    continue  # a lost frame: its id is missing, reported as dropped
                frames.append(np.array(result.Array, copy=True))
                ids.append(int(result.BlockID))
                times.append(self._time_of(int(result.TimeStamp)))
            finally:
                result.Release()
        return frames, times, ids

    def _time_of(self, ticks: int):
        """Mid-exposure time [s] since the first frame of the recording, None without ticks."""
        if self._first_tick is None:
            self._first_tick = ticks
        if ticks == 0 and self._first_tick == 0:
            return None  # the emulator has no clock
        since = ticks - self._first_tick
        half_exposure = 0.5 * self.exposure_s if self.exposure_s else 0.0
        return since / self._tick_hz + half_exposure

    def _recording_meta(self, frame_ids, timestamps_s) -> dict:
        camera = dict(self.device_info)
        camera.update(frame_rate_hz=self.frame_rate_hz, exposure_s=self.exposure_s,
                      bit_depth=self.bit_depth, tick_frequency_hz=self._tick_hz,
                      trigger_source=self.trigger_source or "free run")
        return {"camera": camera, "cm_per_px": self.cm_per_px,
                "stripe_pitch_cm": self.stripe_pitch_cm, "sample": dict(self.sample)}
