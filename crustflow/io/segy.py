"""Sub-bottom ping files as SEG-Y (``pings/*.sgy``, ``*.segy``), read with segyio.

One trace is one ping. Where each ping field sits in the trace header is said by the
``[pings.segy]`` table of ``dive.toml`` (docs/formats.md, "SEG-Y ping files"): every field is
``{byte = N, scale = S, offset = O}``, its value ``header[N] * S + O``; byte positions are the
1-based ones of the SEG-Y standard (``segyio.TraceField``). After decoding, a SEG-Y file obeys
every rule of the NetCDF ping files (:func:`crustflow.io.pings.check_pings`).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..errors import InputError
from .pings import PingFile, check_pings

DEFAULT_PULSE_FREQUENCY_HZ = 200_000.0
# time basis codes (trace bytes 167-168): 1 local, 2 GMT, 3 other, 4 UTC; 0 is "not given", read as UTC
UTC_TIME_BASIS = (0, 2, 4)
DATETIME_BYTES = {"year": 157, "day": 159, "hour": 161, "minute": 163, "second": 165, "basis": 167}
FIELD_DEFAULTS: dict[str, Any] = {
    "time": "datetime",
    "time_fraction": None,
    "sample_interval": {"byte": 117, "scale": 1e-6, "offset": 0.0},     # µs in the standard
    "record_delay": {"byte": 109, "scale": 1e-3, "offset": 0.0},        # ms in the standard
    "gimbal_roll": None,                                                # no standard field: required
    "gimbal_pitch": None,
}
KEYS = tuple(FIELD_DEFAULTS) + ("pulse_frequency_hz",)
SAMPLE_FORMATS = {1: "4-byte IBM float", 2: "4-byte integer", 3: "2-byte integer", 5: "4-byte IEEE float"}


def _trace_bytes() -> set[int]:
    import segyio

    return {int(v) for k, v in vars(segyio.TraceField).items() if not k.startswith("_") and isinstance(v, int)}


def _field(value: Any, path: Path, key: str) -> dict[str, float]:
    where = f"[pings.segy].{key}"
    if not isinstance(value, dict) or set(value) - {"byte", "scale", "offset"} or "byte" not in value:
        raise InputError(path, where, f"expected {{ byte = N, scale = S, offset = O }} (scale, offset optional), got {value!r}")
    byte = value["byte"]
    if isinstance(byte, bool) or not isinstance(byte, int) or byte not in _trace_bytes():
        raise InputError(path, where, f"expected the first byte (1-based) of a SEG-Y trace-header field, got {byte!r}")
    out = {"byte": byte}
    for name, default in (("scale", 1.0), ("offset", 0.0)):
        number = value.get(name, default)
        if isinstance(number, bool) or not isinstance(number, (int, float)) or not math.isfinite(number):
            raise InputError(path, f"{where}.{name}", f"expected a finite number, got {number!r}")
        out[name] = float(number)
    if out["scale"] == 0:
        raise InputError(path, f"{where}.scale", "expected a non-zero scale")
    return out


def parse_mapping(table: Any, path: str | Path) -> dict[str, Any]:
    """The ``[pings.segy]`` table of ``dive.toml`` with its defaults filled in (``None`` for no table).

    ``gimbal_roll`` and ``gimbal_pitch`` may be missing here; reading a SEG-Y file then fails
    naming them.
    """
    path = Path(path)
    table = {} if table is None else table
    if not isinstance(table, dict):
        raise InputError(path, "[pings.segy]", "expected a table")
    unknown = sorted(set(table) - set(KEYS))
    if unknown:
        raise InputError(path, f"[pings.segy].{unknown[0]}", f"expected one of {list(KEYS)}")
    mapping: dict[str, Any] = {}
    for key, default in FIELD_DEFAULTS.items():
        value = table.get(key, default)
        if key == "time" and value == "datetime":
            mapping[key] = "datetime"
        elif value is None:
            mapping[key] = None
        else:
            mapping[key] = _field(value, path, key)
    frequency = table.get("pulse_frequency_hz", DEFAULT_PULSE_FREQUENCY_HZ)
    if isinstance(frequency, bool) or not isinstance(frequency, (int, float)) or not 0 < frequency < 1e8:
        raise InputError(path, "[pings.segy].pulse_frequency_hz", f"expected a frequency in Hz, got {frequency!r}")
    mapping["pulse_frequency_hz"] = float(frequency)
    return mapping


def _values(segy, field: dict[str, float]) -> np.ndarray:
    raw = np.asarray(segy.attributes(field["byte"])[:], dtype=np.float64)
    return raw * field["scale"] + field["offset"]


def _datetime_s(segy, path: Path) -> np.ndarray:
    """Seconds since the epoch from the trace's year, day of year, hour, minute, second."""
    parts = {name: np.asarray(segy.attributes(byte)[:], dtype=np.int64) for name, byte in DATETIME_BYTES.items()}
    limits = {"year": (1970, 2200), "day": (1, 366), "hour": (0, 23), "minute": (0, 59), "second": (0, 59)}
    for name, (low, high) in limits.items():
        bad = (parts[name] < low) | (parts[name] > high)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(path, f"trace {i}, header byte {DATETIME_BYTES[name]} ({name})",
                             f"expected {low}-{high}{' (a 4-digit year)' if name == 'year' else ''}, got {parts[name][i]}")
    bad = ~np.isin(parts["basis"], UTC_TIME_BASIS)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(path, f"trace {i}, header byte 167 (time basis code)",
                         f"expected 0 (not given, read as UTC), 2 (GMT) or 4 (UTC), got {parts['basis'][i]} "
                         "(1 is local time, 3 other): crustflow needs UTC")
    jan1 = (parts["year"] - 1970).astype("datetime64[Y]").astype("datetime64[D]").astype(np.int64)
    days = jan1 + parts["day"] - 1
    return (days * 86400 + parts["hour"] * 3600 + parts["minute"] * 60 + parts["second"]).astype(np.float64)


def _times(segy, mapping: dict[str, Any], path: Path) -> np.ndarray:
    if mapping["time"] == "datetime":
        time = _datetime_s(segy, path)
        if mapping["time_fraction"] is not None:
            time = time + _values(segy, mapping["time_fraction"])
        return time
    return _values(segy, mapping["time"])


def _constant(values: np.ndarray, path: Path, where: str, unit: str) -> float:
    if len(values) and not np.all(values == values[0]):
        i = int(np.argmax(values != values[0]))
        raise InputError(path, f"trace {i}, {where}", f"expected the same value in every trace ({values[0]:g} {unit}), "
                                                      f"got {values[i]:g}")
    return float(values[0]) if len(values) else float("nan")


def _amplitude(segy, path: Path) -> np.ndarray:
    """Traces as int16; float or 4-byte integer samples only when every value is an int16 (no rescaling)."""
    import segyio

    code = int(segy.bin[segyio.BinField.Format])
    if code not in SAMPLE_FORMATS:
        raise InputError(path, "binary header byte 3225 (data sample format)",
                         f"expected one of {SAMPLE_FORMATS} (codes), got {code}")
    traces = np.asarray(segy.trace.raw[:])
    if traces.ndim != 2:
        traces = traces.reshape(len(traces), -1)
    if code == 3:
        return traces.astype(np.int16, copy=False)
    exact = np.isfinite(traces) & (traces == np.rint(traces)) & (traces >= -32768) & (traces <= 32767)
    if not exact.all():
        i, j = (int(v) for v in np.unravel_index(np.argmax(~exact), traces.shape))
        raise InputError(path, f"trace {i}, sample {j}",
                         f"expected ADC counts (integers within ±32767) in {SAMPLE_FORMATS[code]} samples, got "
                         f"{traces[i, j]!r}; crustflow does not rescale amplitudes")
    return traces.astype(np.int16)


def read_segy_pings(path: str | Path, mapping: dict[str, Any] | None, config: Config | None = None) -> PingFile:
    """Read a SEG-Y ping file with the ``[pings.segy]`` ``mapping`` (:func:`parse_mapping`) and validate it."""
    import segyio

    config = config or Config()
    path = Path(path)
    mapping = mapping or parse_mapping(None, path)
    for key in ("gimbal_roll", "gimbal_pitch"):
        if mapping.get(key) is None:
            raise InputError(path, f"dive.toml [pings.segy].{key}",
                             "expected the trace-header field holding this gimbal angle in degrees (SEG-Y has no "
                             "standard one), e.g. { byte = 233, scale = 1e-4 }")
    try:
        with segyio.open(path, "r", ignore_geometry=True, strict=False) as segy:
            amplitude = _amplitude(segy, path)
            time = _times(segy, mapping, path)
            roll = _values(segy, mapping["gimbal_roll"]).astype(np.float32)
            pitch = _values(segy, mapping["gimbal_pitch"]).astype(np.float32)
            interval_s = _constant(_values(segy, mapping["sample_interval"]), path,
                                   f"header byte {mapping['sample_interval']['byte']} (sample interval)", "s")
            delay_s = _constant(_values(segy, mapping["record_delay"]), path,
                                f"header byte {mapping['record_delay']['byte']} (record delay)", "s")
    except InputError:
        raise
    except (RuntimeError, OSError, ValueError, IndexError) as exc:
        raise InputError(path, "file", f"expected a complete SEG-Y file ({type(exc).__name__}: {exc})") from None
    if len(time) and not interval_s > 0:
        raise InputError(path, f"header byte {mapping['sample_interval']['byte']} (sample interval)",
                         f"expected a positive interval, got {interval_s:g} s")
    rate = round(1.0 / interval_s, 6) if len(time) else config.sample_rate_hz
    pings = PingFile(time=time, amplitude=amplitude, gimbal_roll=roll, gimbal_pitch=pitch, sample_rate_hz=rate,
                     record_delay_s=0.0 if not len(time) else delay_s, pulse_frequency_hz=mapping["pulse_frequency_hz"])
    names = {"time": "trace-header time" + ("" if mapping["time_fraction"] else
                                            " (whole seconds: map [pings.segy].time_fraction for sub-second times)"),
             "gimbal_roll": f"header byte {mapping['gimbal_roll']['byte']} (gimbal_roll)",
             "gimbal_pitch": f"header byte {mapping['gimbal_pitch']['byte']} (gimbal_pitch)",
             "sample_rate_hz": f"header byte {mapping['sample_interval']['byte']} (sample interval)",
             "sample": "samples per trace", "ping": "traces",
             "pulse_frequency_hz": "dive.toml [pings.segy].pulse_frequency_hz",
             "record_delay_s": f"header byte {mapping['record_delay']['byte']} (record delay)"}
    return check_pings(path, pings, config, names=names)


def _raw(values: np.ndarray, field: dict[str, float], path: Path, key: str) -> np.ndarray:
    raw = np.rint((np.asarray(values, np.float64) - field["offset"]) / field["scale"])
    if np.abs(raw).max(initial=0) > 2**31 - 1:
        raise InputError(path, f"[pings.segy].{key}", "the values do not fit the header field at this scale")
    return raw.astype(np.int64)


def write_segy_pings(path: str | Path, pings: PingFile, mapping: dict[str, Any]) -> None:
    """Write ``pings`` as SEG-Y (2-byte integer samples) with the header positions of ``mapping``.

    Used by the simulator (``--ping-format segy``) and the tests. Times need ``time = "datetime"``
    with a ``time_fraction`` field, or a ``time`` field; angles and times are rounded to the
    fields' resolution.
    """
    import segyio

    path = Path(path)
    n, n_samples = pings.amplitude.shape
    spec = segyio.spec()
    spec.format = 3
    spec.samples = list(range(n_samples))
    spec.tracecount = n
    headers: dict[int, np.ndarray] = {}
    if mapping["time"] == "datetime":
        whole = np.floor(pings.time).astype(np.int64)
        moment = whole.astype("datetime64[s]")
        year = moment.astype("datetime64[Y]")
        headers[157] = year.astype(np.int64) + 1970
        headers[159] = (moment.astype("datetime64[D]") - year.astype("datetime64[D]")).astype(np.int64) + 1
        seconds_of_day = whole % 86400
        headers[161], headers[163], headers[165] = seconds_of_day // 3600, seconds_of_day // 60 % 60, seconds_of_day % 60
        headers[167] = np.full(n, 4)                                    # UTC
        if mapping["time_fraction"] is not None:
            headers[mapping["time_fraction"]["byte"]] = _raw(pings.time - whole, mapping["time_fraction"], path, "time_fraction")
    else:
        headers[mapping["time"]["byte"]] = _raw(pings.time, mapping["time"], path, "time")
    interval = np.full(n, 1.0 / pings.sample_rate_hz)
    headers[mapping["sample_interval"]["byte"]] = _raw(interval, mapping["sample_interval"], path, "sample_interval")
    headers[mapping["record_delay"]["byte"]] = _raw(np.full(n, pings.record_delay_s), mapping["record_delay"], path,
                                                    "record_delay")
    for key in ("gimbal_roll", "gimbal_pitch"):
        headers[mapping[key]["byte"]] = _raw(getattr(pings, key), mapping[key], path, key)
    headers[115] = np.full(n, n_samples)                                # samples in this trace
    with segyio.create(str(path), spec) as segy:
        for i in range(n):
            segy.header[i] = {byte: int(values[i]) for byte, values in headers.items()}
        segy.trace.raw[:] = np.ascontiguousarray(pings.amplitude, dtype=np.int16)
        segy.bin.update({segyio.BinField.Samples: n_samples, segyio.BinField.Format: 3,
                         segyio.BinField.Interval: int(round(1e6 / pings.sample_rate_hz))})
