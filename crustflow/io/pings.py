"""Acoustic ping files (``pings/*.nc``, NetCDF4/HDF5)."""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Config
from ..errors import InputError
from .tables import check_increasing


def default_pulse(sample_rate_hz: float, frequency_hz: float, length_s: float = 20e-6, decay_s: float = 4e-6) -> np.ndarray:
    """The reference waveform when a file has no ``pulse``: ``exp(-t/4us) sin(2 pi f t)``, 0 <= t < 20 us."""
    t = np.arange(int(round(length_s * sample_rate_hz))) / sample_rate_hz
    return (np.exp(-t / decay_s) * np.sin(2 * np.pi * frequency_hz * t)).astype(np.float32)


@dataclass
class PingFile:
    time: np.ndarray                    # (ping,) float64 transmit time, s since epoch
    amplitude: np.ndarray               # (ping, sample) int16 ADC counts
    gimbal_roll: np.ndarray             # (ping,) float32 deg
    gimbal_pitch: np.ndarray            # (ping,) float32 deg
    sample_rate_hz: float
    record_delay_s: float
    pulse_frequency_hz: float
    pulse: np.ndarray | None = field(default=None)   # (pulse_sample,) float32

    def __len__(self) -> int:
        return len(self.time)


def _attr(attrs, name: str, path: Path, default: float | None = None) -> float:
    if name not in attrs:
        if default is not None:
            return default
        raise InputError(path, f"attribute {name!r}", "expected this global attribute")
    value = np.asarray(attrs[name]).ravel()
    if value.size != 1 or not np.issubdtype(value.dtype, np.number) or not np.isfinite(value[0]):
        raise InputError(path, f"attribute {name!r}", f"expected one finite number, got {attrs[name]!r}")
    return float(value[0])


# The units the contract fixes (docs/formats.md), as a file may spell them in its variables' ``units`` attribute
# (CF / UDUNITS spellings, case and surrounding blanks ignored). A variable without ``units`` is in the contract's
# unit. Radians are converted to degrees (the one other unit an angle is given in, and unambiguous); any other
# unit is rejected, naming the variable, its units and the expected ones.
DEGREES = ("degree", "degrees", "deg", "arc_degree", "angular_degree", "°")
RADIANS = ("radian", "radians", "rad")
COUNTS = ("count", "counts", "adc count", "adc counts", "adc_counts", "1", "")
SECONDS_SINCE_EPOCH = re.compile(r"^(s|sec|secs|second|seconds)( since 1970-0?1-0?1([ t]00:00(:00(\.0+)?)?)?"
                                 r" ?(z|utc|gmt|\+00(:?00)?)?)?$")
RAW = "amplitude"            # raw ADC counts: CF packing (scale_factor, add_offset) would make them something else
PACKING = ("scale_factor", "add_offset")


def _units(var) -> str | None:
    """The variable's ``units`` attribute as lower-case text, or None when it has none."""
    if "units" not in var.attrs:
        return None
    value = var.attrs["units"]
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    value = np.asarray(value).ravel()[0] if not isinstance(value, str) else value
    return " ".join(str(value).strip().lower().split())


def _check_units(path: Path, name: str, var, values: np.ndarray) -> np.ndarray:
    """Values in the contract's unit: radians converted to degrees for the gimbal angles, anything else that
    is not the contract's unit an error naming the variable, its units and the expected ones."""
    units = _units(var)
    if units is None:
        return values
    if name == "time":
        if SECONDS_SINCE_EPOCH.match(units):
            return values
        expected = "seconds since 1970-01-01T00:00:00Z"
    elif name == "amplitude":
        if units in COUNTS:
            return values
        expected = "ADC counts ('counts', '1' or none)"
    else:
        if units in DEGREES:
            return values
        if units in RADIANS:
            return np.degrees(values.astype(np.float64)).astype(values.dtype)
        expected = "degrees ('degree', 'degrees', 'deg'; 'radians' are converted)"
    raise InputError(path, f"variable {name!r}", f"expected units of {expected}, got units = {var.attrs['units']!r}")


def _unpacked(path: Path, name: str, var, dtype: np.dtype) -> np.ndarray:
    """The variable's values with CF packing applied (``raw * scale_factor + add_offset``) for the variables whose
    contract is a physical value; ``amplitude``, raw counts by contract, is rejected when packed. Without packing
    the stored type must be the contract's, in any byte order (values are returned in native order)."""
    packing = {key: var.attrs[key] for key in PACKING if key in var.attrs}
    if packing and name == RAW:
        found = ", ".join(f"{key} = {_number(value)}" for key, value in packing.items())
        raise InputError(path, f"variable {name!r}", f"expected raw ADC counts without CF packing, got {found} (the "
                         f"values would not be counts; write the raw counts as int16)")
    stored = var.dtype
    if packing:
        if stored.kind not in "iuf":
            raise InputError(path, f"variable {name!r}", f"expected numbers to unpack with {', '.join(packing)}, got {stored}")
        scale, offset = (_finite_attr(path, name, key, packing.get(key, default)) for key, default in
                         (("scale_factor", 1.0), ("add_offset", 0.0)))
        return (np.asarray(var[...]).astype(np.float64) * scale + offset).astype(dtype)
    if stored.kind != dtype.kind or stored.itemsize != dtype.itemsize:
        raise InputError(path, f"variable {name!r}", f"expected dtype {dtype} (either byte order), got {stored}")
    return np.asarray(var[...]).astype(dtype, copy=False)


def _number(value) -> str:
    value = np.asarray(value).ravel()
    return f"{value[0]:g}" if value.size == 1 and np.issubdtype(value.dtype, np.number) else repr(value.tolist())


def _finite_attr(path: Path, name: str, key: str, value) -> float:
    array = np.asarray(value).ravel()
    if array.size != 1 or not np.issubdtype(array.dtype, np.number) or not np.isfinite(array[0]):
        raise InputError(path, f"variable {name!r}, attribute {key!r}", f"expected one finite number, got {value!r}")
    return float(array[0])


# NetCDF3 ("classic", 64-bit offset, 64-bit data: CDF-1, -2, -5) begins with these bytes; NetCDF4 is HDF5
NETCDF3_SIGNATURES = {b"CDF\x01": "classic", b"CDF\x02": "64-bit offset", b"CDF\x05": "64-bit data (CDF-5)"}


def _check_signature(path: Path) -> None:
    """An empty file and a NetCDF3 file are said as such, not as a NetCDF4 file cut short."""
    try:
        with open(path, "rb") as stream:
            head = stream.read(4)
    except OSError:
        return                          # said by the reader below
    if not head:
        raise InputError(path, "file", "expected a NetCDF4/HDF5 file, got an empty file (0 bytes)")
    if head in NETCDF3_SIGNATURES:
        raise InputError(path, "file", f"expected NetCDF4/HDF5, got NetCDF3 {NETCDF3_SIGNATURES[head]} format "
                         f"(convert it, e.g. nccopy -k nc4 in.nc out.nc)")


def read_pings(path: str | Path, config: Config | None = None) -> PingFile:
    """Read and validate a ping file against the format and the dive's sample rate and record length."""
    import h5netcdf

    config = config or Config()
    path = Path(path)
    _check_signature(path)
    try:
        handle = h5netcdf.File(path, "r")
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(path, "file", f"expected a complete NetCDF4/HDF5 file ({type(exc).__name__}: {exc})") from None
    try:
        with handle as nc:
            for dim in ("ping", "sample"):
                if dim not in nc.dimensions:
                    raise InputError(path, f"dimension {dim!r}", f"expected this dimension; file has {list(nc.dimensions)}")
            wanted = {"time": (("ping",), "f8"), "amplitude": (("ping", "sample"), "i2"),
                      "gimbal_roll": (("ping",), "f4"), "gimbal_pitch": (("ping",), "f4")}
            arrays = {}
            for name, (dims, dtype) in wanted.items():
                if name not in nc.variables:
                    raise InputError(path, f"variable {name!r}", f"expected this variable; file has {list(nc.variables)}")
                var = nc.variables[name]
                if tuple(var.dimensions) != dims:
                    raise InputError(path, f"variable {name!r}", f"expected dimensions {dims}, got {tuple(var.dimensions)}")
                arrays[name] = _check_units(path, name, var, _unpacked(path, name, var, np.dtype(dtype)))
            pulse = None
            if "pulse" in nc.variables:
                pulse = np.asarray(nc.variables["pulse"][...], dtype=np.float32)
                if pulse.ndim != 1 or pulse.size < 2 or not np.isfinite(pulse).all():
                    raise InputError(path, "variable 'pulse'", "expected a finite 1-D waveform of at least 2 samples")
            rate = _attr(nc.attrs, "sample_rate_hz", path)
            delay = _attr(nc.attrs, "record_delay_s", path, default=0.0)
            frequency = _attr(nc.attrs, "pulse_frequency_hz", path)
    except InputError:
        raise
    except (OSError, ValueError, KeyError, RuntimeError) as exc:  # truncated datasets fail on read
        raise InputError(path, "file", f"expected a complete NetCDF4/HDF5 file ({type(exc).__name__}: {exc})") from None

    pings = PingFile(time=arrays["time"], amplitude=arrays["amplitude"], gimbal_roll=arrays["gimbal_roll"],
                     gimbal_pitch=arrays["gimbal_pitch"], sample_rate_hz=rate, record_delay_s=delay,
                     pulse_frequency_hz=frequency, pulse=pulse)
    return check_pings(path, pings, config)


def check_pings(path: Path, pings: PingFile, config: Config, *, names: dict[str, str] | None = None) -> PingFile:
    """The rules every ping file obeys, whatever its format (NetCDF, SEG-Y); ``names`` say where a field
    came from in the file (``{"time": "variable 'time'", ...}``) so that errors name it."""
    names = {"time": "variable 'time'", "gimbal_roll": "variable 'gimbal_roll'", "gimbal_pitch": "variable 'gimbal_pitch'",
             "sample_rate_hz": "attribute 'sample_rate_hz'", "sample": "dimension 'sample'", "ping": "dimension 'ping'",
             "pulse_frequency_hz": "attribute 'pulse_frequency_hz'", "record_delay_s": "attribute 'record_delay_s'",
             **(names or {})}
    rate, delay, frequency = pings.sample_rate_hz, pings.record_delay_s, pings.pulse_frequency_hz
    arrays = {"time": pings.time, "amplitude": pings.amplitude, "gimbal_roll": pings.gimbal_roll,
              "gimbal_pitch": pings.gimbal_pitch}
    if abs(rate - config.sample_rate_hz) > 1e-6 * config.sample_rate_hz:
        raise InputError(path, names["sample_rate_hz"], f"expected {config.sample_rate_hz:g} Hz (the dive's), got {rate:g}")
    if arrays["amplitude"].shape[1] != config.samples_per_ping:
        raise InputError(path, names["sample"], f"expected {config.samples_per_ping} samples per ping, got {arrays['amplitude'].shape[1]}")
    if len(arrays["time"]) == 0:
        raise InputError(path, names["ping"], "expected at least one ping, got none")
    if not 0 < frequency < rate / 2:
        raise InputError(path, names["pulse_frequency_hz"], f"expected a frequency below Nyquist ({rate / 2:g} Hz), got {frequency:g}")
    if delay < 0:
        raise InputError(path, names["record_delay_s"], f"expected a delay >= 0 s, got {delay}")
    bad = ~np.isfinite(arrays["time"])
    if bad.any():
        raise InputError(path, f"{names['time']}, ping {int(np.argmax(bad))}", "expected a finite value (NaN in a required field)")
    check_increasing(arrays["time"], path, names["time"], row_offset=0, unit="ping")
    # Gimbal angles are kept as recorded, also when not finite or past the stops: a bad angle is a fault of
    # that ping, not of the file. The acoustic stage checks them against the dive's probe range
    # (dive.toml [probe]; crustflow.acoustic.pose), clips those just past a stop and flags the others.
    return pings
