"""A cruise in a vendor's own formats, converted to crustflow's input contract and run to a report.

Three steps, each a sub-command (docs/own-cruise.md walks through them):

    python docs/examples/own_cruise.py make    WORK/vendor            # a small foreign-format cruise
    python docs/examples/own_cruise.py convert WORK/vendor WORK/incoming
    python docs/examples/own_cruise.py run     WORK/incoming/OWN01 WORK/OWN01.zarr WORK/report

or all three with ``python docs/examples/own_cruise.py all WORK [--tiny]``.

The "vendor" cruise stands for what a ship's systems deliver: navigation as tab-separated text
with ISO-8601 times, WGS84 latitude/longitude and attitude in radians; the camera's point cloud
as ASCII ``x y z r g b t`` files; the sub-bottom profiler's SEG-Y with its own header layout; the
expert labels as WGS84 GeoJSON; the samples with crust thickness in centimetres. Here it is made
from crustflow's simulator, so that the example needs no data from outside.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pyproj

CRUISE = "OWN01"
VENDOR_CRS = "EPSG:32654"          # the survey's projected CRS (UTM 54N), told by the vendor's documentation
# where the vendor's SEG-Y export keeps each ping field (from its documentation)
VENDOR_SEGY_LAYOUT = {
    "time_fraction": {"byte": 225, "scale": 1e-6},       # microseconds of the second
    "sample_interval": {"byte": 117, "scale": 1e-9},     # nanoseconds (0.5 us does not fit the standard's us)
    "gimbal_roll": {"byte": 233, "scale": 1e-4},         # 1e-4 degrees
    "gimbal_pitch": {"byte": 237, "scale": 1e-4},
    "pulse_frequency_hz": 200000.0,
}
LEVER_ARM_M = (0.40, 0.0, 0.35)   # probe gimbal centre: forward, starboard, down of the navigation reference


# --- 1. make: a small cruise in the vendor's formats ------------------------------------------------
def make_vendor_cruise(out: Path, *, minutes: float, decimate: int) -> Path:
    from crustflow.io.points import read_tile
    from crustflow.simulate import simulate_cruise

    with tempfile.TemporaryDirectory() as tmp:
        sim = simulate_cruise(Path(tmp), CRUISE, dives=2, minutes=minutes, seed=4, decimate=decimate, labels=True,
                              ping_format="segy")
        to_wgs84 = pyproj.Transformer.from_crs(VENDOR_CRS, "EPSG:4326", always_xy=True)
        for dive_dir in sorted(d for d in sim.iterdir() if d.is_dir() and not d.name.endswith("-truth")):
            target = out / dive_dir.name
            (target / "camera").mkdir(parents=True, exist_ok=True)
            (target / "sbp").mkdir(exist_ok=True)
            nav = pd.read_csv(dive_dir / "nav.csv")
            lon, lat = to_wgs84.transform(nav.x.values, nav.y.values)
            pd.DataFrame({
                "timestamp": pd.to_datetime(nav.time, unit="s", utc=True).dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
                "latitude": lat, "longitude": lon, "depth_m": nav.depth, "dvl_altitude_m": nav.altitude,
                "roll_rad": np.radians(nav.roll), "pitch_rad": np.radians(nav.pitch),
                "heading_rad": np.radians(nav.heading)}).to_csv(target / "navigation.txt", sep="\t", index=False,
                                                                 float_format="%.9f")
            for tile in sorted((dive_dir / "points").iterdir()):
                points = read_tile(tile)
                np.savetxt(target / "camera" / f"{tile.stem}.xyz",
                           np.column_stack([points.x, points.y, points.z, points.red, points.green, points.blue,
                                            points.time]),
                           fmt=["%.4f", "%.4f", "%.4f", "%d", "%d", "%d", "%.6f"])
            for ping_file in sorted((dive_dir / "pings").iterdir()):
                shutil.copyfile(ping_file, target / "sbp" / ping_file.name)
            if (dive_dir / "labels.geojson").exists():
                doc = json.loads((dive_dir / "labels.geojson").read_text())
                for feature in doc["features"]:
                    feature["geometry"]["coordinates"] = [
                        [list(to_wgs84.transform(x, y)) for x, y in ring] for ring in feature["geometry"]["coordinates"]]
                (target / "annotations_wgs84.geojson").write_text(json.dumps(doc))
        samples = pd.read_csv(sim / "samples.csv")
        lon, lat = to_wgs84.transform(samples.x.values, samples.y.values)
        pd.DataFrame({"Sample": samples.sample_id, "Lat": lat, "Lon": lon, "Depth (m)": samples.depth,
                      "Crust (cm)": samples.thickness_mm / 10.0}).to_csv(out / "rov_samples.csv", index=False)
    return out


# --- 2. convert: vendor formats -> crustflow's input contract (docs/formats.md) ------------------------
def convert_nav(src: Path, dst: Path) -> None:
    """Tab-separated ISO times, lat/lon and radians -> nav.csv: epoch seconds, lat/lon (crustflow projects
    them to the dive CRS), depth positive down, angles in degrees."""
    nav = pd.read_csv(src, sep="\t")
    time_s = ((pd.to_datetime(nav.timestamp, utc=True) - pd.Timestamp(0, tz="UTC")) / pd.Timedelta(seconds=1)).to_numpy()
    pd.DataFrame({"time": time_s, "lat": nav.latitude, "lon": nav.longitude, "depth": nav.depth_m,
                  "altitude": nav.dvl_altitude_m, "roll": np.degrees(nav.roll_rad), "pitch": np.degrees(nav.pitch_rad),
                  "heading": np.degrees(nav.heading_rad) % 360.0}).to_csv(dst, index=False, float_format="%.9f")


def convert_points(src: Path, dst: Path) -> None:
    """ASCII x y z r g b t -> binary little-endian PLY (x, y, z double; colour uchar; time double)."""
    from plyfile import PlyData, PlyElement

    columns = np.loadtxt(src, ndmin=2)
    vertex = np.empty(len(columns), [("x", "f8"), ("y", "f8"), ("z", "f8"), ("red", "u1"), ("green", "u1"),
                                     ("blue", "u1"), ("time", "f8")])
    for k, name in enumerate(vertex.dtype.names):
        vertex[name] = columns[:, k]
    PlyData([PlyElement.describe(vertex, "vertex")], text=False, byte_order="<").write(str(dst))


def convert_labels(src: Path, dst: Path, crs: str) -> None:
    """WGS84 GeoJSON -> labels.geojson in the dive CRS (crustflow reads labels in the dive CRS)."""
    to_crs = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    doc = json.loads(src.read_text())
    for feature in doc["features"]:
        feature["geometry"]["coordinates"] = [[list(to_crs.transform(lon, lat)) for lon, lat in ring]
                                              for ring in feature["geometry"]["coordinates"]]
    dst.write_text(json.dumps(doc))


def dive_toml(dive: str) -> str:
    segy = "\n".join(f"{key} = " + ("{ " + ", ".join(f"{k} = {v!r}" for k, v in value.items()) + " }"
                                   if isinstance(value, dict) else repr(value))
                     for key, value in VENDOR_SEGY_LAYOUT.items())
    return (f'[dive]\nid = "{dive}"\ncruise = "{CRUISE}"\nvehicle = "vendor AUV"\nkind = "auv"\ncrs = "{VENDOR_CRS}"\n\n'
            f"[probe]\nlever_arm_m = {list(LEVER_ARM_M)}\n\n[sound]\nwater_m_s = 1500.0\n\n[pings.segy]\n{segy}\n")


def convert_cruise(vendor: Path, incoming: Path, *, constants: dict | None = None) -> Path:
    cruise = incoming / CRUISE
    cruise.mkdir(parents=True, exist_ok=True)
    lines = [f'[cruise]\nid = "{CRUISE}"\ncrs = "{VENDOR_CRS}"\n']
    if constants:
        lines.append("[constants]\n" + "".join(f"{k} = {v}\n" for k, v in constants.items()))
    (cruise / "cruise.toml").write_text("\n".join(lines))
    for src in sorted(d for d in vendor.iterdir() if d.is_dir()):
        dive = cruise / src.name
        (dive / "points").mkdir(parents=True, exist_ok=True)
        (dive / "pings").mkdir(exist_ok=True)
        (dive / "dive.toml").write_text(dive_toml(src.name))
        convert_nav(src / "navigation.txt", dive / "nav.csv")
        for xyz in sorted((src / "camera").glob("*.xyz")):
            convert_points(xyz, dive / "points" / f"{xyz.stem}.ply")
        for sgy in sorted((src / "sbp").glob("*.sgy")):
            shutil.copyfile(sgy, dive / "pings" / sgy.name)        # SEG-Y is read as it is, with [pings.segy]
        if (src / "annotations_wgs84.geojson").exists():
            convert_labels(src / "annotations_wgs84.geojson", dive / "labels.geojson", VENDOR_CRS)
        (dive / "COMPLETE").touch()                                 # everything of this dive is there
    samples = pd.read_csv(vendor / "rov_samples.csv")
    pd.DataFrame({"sample_id": samples.Sample, "lat": samples.Lat, "lon": samples.Lon, "depth": samples["Depth (m)"],
                  "thickness_mm": samples["Crust (cm)"] * 10.0}).to_csv(cruise / "samples.csv", index=False)
    return cruise


# --- 3. run: ingest, train, process, report --------------------------------------------------------
def crustflow(*args: str) -> None:
    print("$ crustflow " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "crustflow.cli", *args], check=True)


def run(cruise: Path, store: Path, report: Path, *, scheduler: str = "processes", sequential: bool = False) -> None:
    crustflow("ingest", str(cruise), "--store", str(store), "--settle", "0")
    crustflow("status", "--store", str(store))
    # dive D02 has labels of all three classes; D01 (crust and sediment only) cross-validates
    crustflow("train", "--store", str(store), "--dive", f"{CRUISE}-D02", "--cv-dive", f"{CRUISE}-D01", "--name", "own",
              "--scheduler", scheduler)
    crustflow("process", "--store", str(store), "--model", "own", *(["--sequential"] if sequential else []))
    crustflow("summary", "--store", str(store))
    crustflow("report", "--store", str(store), "--out", str(report))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="step", required=True)
    make = sub.add_parser("make", help="write a small foreign-format cruise")
    make.add_argument("vendor", type=Path)
    make.add_argument("--minutes", type=float, default=6.0)
    convert = sub.add_parser("convert", help="convert it to a crustflow cruise folder")
    convert.add_argument("vendor", type=Path)
    convert.add_argument("incoming", type=Path)
    go = sub.add_parser("run", help="ingest, train, process and report")
    go.add_argument("cruise", type=Path)
    go.add_argument("store", type=Path)
    go.add_argument("report", type=Path)
    every = sub.add_parser("all", help="make, convert and run in WORK")
    every.add_argument("work", type=Path)
    every.add_argument("--tiny", action="store_true", help="the smallest cruise that runs (what the test uses)")
    args = parser.parse_args(argv)
    if args.step == "make":
        make_vendor_cruise(args.vendor, minutes=args.minutes, decimate=8)
    elif args.step == "convert":
        convert_cruise(args.vendor, args.incoming)
    elif args.step == "run":
        run(args.cruise, args.store, args.report)
    else:
        vendor = make_vendor_cruise(args.work / "vendor", minutes=4.0 if args.tiny else 6.0,
                                    decimate=16 if args.tiny else 8)
        # a tiny cruise has few labelled cells: smaller training and test splits
        constants = {"train_cells": 400, "test_cells": 400} if args.tiny else None
        cruise = convert_cruise(vendor, args.work / "incoming", constants=constants)
        run(cruise, args.work / f"{CRUISE}.zarr", args.work / "report", scheduler="threads" if args.tiny else "processes",
            sequential=args.tiny)


if __name__ == "__main__":
    main()
