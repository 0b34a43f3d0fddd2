"""``cruise.toml`` and ``dive.toml``: metadata, CRS and constants."""
from __future__ import annotations

import difflib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
from pyproj.exceptions import CRSError

from ..config import Config
from ..errors import ConfigError, InputError
from .files import MAX_TOML_BYTES, read_bounded_text

GIMBAL_RANGE_DEG = (15.0, 45.0)     # default stops of the gimbal (roll, pitch), formats.md
ID_PATTERN = re.compile(r"^[A-Za-z0-9_.-]+$")
# what each TOML may hold (formats.md); anything else is an error, a near miss gets a suggestion
# (the gimbal stops are read by the acoustic stage's pose checks, issue #14; [pings.segy] by crustflow.io.segy, #17)
DIVE_TOML_KEYS = {"dive": {"id", "cruise", "vehicle", "kind", "crs"},
                  "probe": {"lever_arm_m", "gimbal_roll_range_deg", "gimbal_pitch_range_deg"},
                  "sound": {"water_m_s"}, "pings": None}
CRUISE_TOML_KEYS = {"cruise": {"id", "crs"}, "constants": None}     # constants: checked by Config


def check_id(value: Any, path: str | Path, field_name: str) -> str:
    """An id safe to use as a store path component: ``[A-Za-z0-9_.-]+``, not ``.``/``..``."""
    if not isinstance(value, str) or not ID_PATTERN.match(value) or value in {".", ".."}:
        raise InputError(path, field_name, f"expected an id of letters, digits, '_', '.', '-' only, got {value!r}")
    return value


def projected_crs(value: Any, path: str | Path, field_name: str) -> pyproj.CRS:
    """A projected CRS in metres, or an :class:`InputError` naming the field."""
    try:
        crs = pyproj.CRS.from_user_input(value)
    except (CRSError, TypeError) as exc:
        raise InputError(path, field_name, f"expected a CRS such as 'EPSG:32654', got {value!r} ({exc})") from None
    if not crs.is_projected:
        raise InputError(path, field_name, f"expected a projected CRS (metres), got geographic {value!r}")
    units = {axis.unit_name for axis in crs.axis_info}
    if not units <= {"metre", "meter"}:
        raise InputError(path, field_name, f"expected a CRS in metres, got units {sorted(units)} for {value!r}")
    return crs


def project_lonlat(lon_deg: np.ndarray, lat_deg: np.ndarray, crs: pyproj.CRS) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 longitude/latitude (degrees) to x/y (m) in ``crs``."""
    transformer = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    lon, lat = np.atleast_1d(np.asarray(lon_deg, float)), np.atleast_1d(np.asarray(lat_deg, float))
    # pyproj takes a one-element array for a scalar point (and numpy warns); give it a longer one
    x, y = transformer.transform(np.append(lon, lon[:1]), np.append(lat, lat[:1]))
    return np.asarray(x)[:-1], np.asarray(y)[:-1]


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(read_bounded_text(path, MAX_TOML_BYTES))
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise InputError(path, "file", f"expected valid TOML ({exc})") from None


def _near(name: str, known) -> str:
    close = difflib.get_close_matches(name, sorted(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else f"; expected one of {sorted(known)}"


def check_known_keys(doc: dict, allowed: dict[str, set[str] | None], path: Path) -> None:
    """Unknown tables and keys are errors naming them (``water_ms`` -> did you mean ``water_m_s``?)."""
    for name, value in doc.items():
        if name not in allowed:
            raise InputError(path, f"[{name}]", "unknown table" + _near(name, allowed))
        keys = allowed[name]
        if keys is None or not isinstance(value, dict):
            continue
        for key in value:
            if key not in keys:
                raise InputError(path, f"[{name}].{key}", "unknown key" + _near(key, keys))


def _table(doc: dict, name: str, path: Path, required: bool = True) -> dict:
    value = doc.get(name)
    if value is None:
        if required:
            raise InputError(path, f"[{name}]", "expected this table")
        return {}
    if not isinstance(value, dict):
        raise InputError(path, f"[{name}]", "expected a table")
    return value


def _number(table: dict, key: str, path: Path, where: str, default: float | None = None) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise InputError(path, f"{where}.{key}", f"expected a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class DiveMeta:
    id: str
    cruise: str
    vehicle: str
    kind: str
    crs: str
    lever_arm_m: tuple[float, float, float] | None
    water_m_s: float
    extra: dict[str, Any] = field(default_factory=dict)
    # [probe] gimbal_roll_range_deg / gimbal_pitch_range_deg: the gimbal's stops (formats.md: +-15, +-45)
    gimbal_range_deg: tuple[float, float] = GIMBAL_RANGE_DEG
    segy: dict[str, Any] | None = None      # the [pings.segy] mapping, defaults filled in (crustflow.io.segy)

    @property
    def has_probe(self) -> bool:
        return self.lever_arm_m is not None

    def to_attrs(self) -> dict[str, Any]:
        return {
            "id": self.id, "cruise": self.cruise, "vehicle": self.vehicle, "kind": self.kind,
            "crs": self.crs, "lever_arm_m": list(self.lever_arm_m) if self.lever_arm_m else None,
            "water_m_s": self.water_m_s, "gimbal_range_deg": list(self.gimbal_range_deg),
            **({"segy": self.segy} if self.segy is not None else {}),
        }

    @classmethod
    def from_attrs(cls, attrs: dict[str, Any]) -> "DiveMeta":
        arm = attrs.get("lever_arm_m")
        return cls(attrs["id"], attrs["cruise"], attrs["vehicle"], attrs["kind"], attrs["crs"],
                   tuple(arm) if arm else None, float(attrs["water_m_s"]),
                   gimbal_range_deg=tuple(attrs.get("gimbal_range_deg") or GIMBAL_RANGE_DEG), segy=attrs.get("segy"))


def read_dive_toml(path: str | Path, *, folder_name: str | None = None, config: Config | None = None) -> DiveMeta:
    """Read and validate a ``dive.toml``; its lever arm within ``config.max_lever_arm_m`` (the cruise's; the
    defaults without one).

    ``folder_name``, when given, must equal ``[dive].id``: the folder and the
    metadata would otherwise disagree about which dive the files belong to.
    """
    config = config or Config()
    path = Path(path)
    doc = _read_toml(path)
    check_known_keys(doc, DIVE_TOML_KEYS, path)
    dive = _table(doc, "dive", path)
    dive_id = check_id(dive.get("id"), path, "[dive].id")
    if folder_name is not None and folder_name != dive_id:
        raise InputError(path, "[dive].id", f"expected the folder name {folder_name!r}, got {dive_id!r}")
    cruise = check_id(dive.get("cruise"), path, "[dive].cruise")
    kind = dive.get("kind")
    if kind not in ("auv", "rov"):
        raise InputError(path, "[dive].kind", f"expected 'auv' or 'rov', got {kind!r}")
    vehicle = dive.get("vehicle", "")
    if not isinstance(vehicle, str):
        raise InputError(path, "[dive].vehicle", f"expected text, got {vehicle!r}")
    crs = projected_crs(dive.get("crs"), path, "[dive].crs")
    probe = _table(doc, "probe", path, required=False)
    lever_arm = None
    if "probe" in doc:
        arm = probe.get("lever_arm_m")
        if (not isinstance(arm, list) or len(arm) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in arm)):
            raise InputError(path, "[probe].lever_arm_m", f"expected 3 numbers (forward, starboard, down) in m, got {arm!r}")
        lever_arm = tuple(float(v) for v in arm)
        if not all(np.isfinite(v) and abs(v) <= config.max_lever_arm_m for v in lever_arm):
            raise InputError(path, "[probe].lever_arm_m", f"expected each component within ±{config.max_lever_arm_m:g} "
                             f"m of the vehicle's reference point (metres, not millimetres; max_lever_arm_m), got "
                             f"{list(lever_arm)}")
    gimbal_range = tuple(_number(probe, f"gimbal_{axis}_range_deg", path, "[probe]", default=default)
                         for axis, default in zip(("roll", "pitch"), GIMBAL_RANGE_DEG))
    for axis, value in zip(("roll", "pitch"), gimbal_range):
        if not 0 < value <= 90:
            raise InputError(path, f"[probe].gimbal_{axis}_range_deg", f"expected a stop in (0, 90] degrees, got {value}")
    sound = _table(doc, "sound", path, required=False)
    water = _number(sound, "water_m_s", path, "[sound]", default=1500.0)
    if not 1400.0 <= water <= 1600.0:
        raise InputError(path, "[sound].water_m_s", f"expected a sound speed in sea water (1400-1600 m/s), got {water}")
    segy = None
    if "pings" in doc:
        from .segy import parse_mapping

        pings = _table(doc, "pings", path)
        unknown = sorted(set(pings) - {"segy"})
        if unknown:
            raise InputError(path, f"[pings].{unknown[0]}", "expected only the table [pings.segy]")
        segy = parse_mapping(pings.get("segy"), path) if "segy" in pings else None
    return DiveMeta(dive_id, cruise, vehicle, kind, crs.to_string(), lever_arm, water, {}, gimbal_range, segy)


@dataclass(frozen=True)
class CruiseMeta:
    id: str
    crs: str | None
    config: Config


def read_cruise_toml(path: str | Path | None, *, folder_name: str) -> CruiseMeta:
    """Read ``cruise.toml`` (optional: ``None`` or a missing file gives the defaults)."""
    if path is None or not Path(path).exists():
        return CruiseMeta(check_id(folder_name, folder_name, "cruise folder name"), None, Config())
    path = Path(path)
    doc = _read_toml(path)
    check_known_keys(doc, CRUISE_TOML_KEYS, path)
    cruise = _table(doc, "cruise", path, required=False)
    cruise_id = check_id(cruise.get("id", folder_name), path, "[cruise].id")
    crs = cruise.get("crs")
    crs_text = projected_crs(crs, path, "[cruise].crs").to_string() if crs is not None else None
    constants = _table(doc, "constants", path, required=False)
    for key in constants:
        if key not in Config.model_fields:
            raise InputError(path, f"[constants].{key}", "unknown constant" + _near(key, Config.model_fields))
    try:
        config = Config.from_mapping(constants, source=f"{path} [constants]")
    except ConfigError as exc:
        raise InputError(path, "[constants]", str(exc)) from None
    return CruiseMeta(cruise_id, crs_text, config)
