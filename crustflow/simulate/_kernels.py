"""Numba kernels of the survey simulator: procedural seafloor, laser lines, echoes.

Everything is a pure function of position and the scene parameters (hash
noise, no random state), so results do not depend on thread scheduling and
the same seed gives the same bytes.  Coordinates are local (metres from the
scene origin).
"""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._numba import njit

# --- scene parameter vector (see scene.py SCENE_FIELDS for the names) -------------
P_SEED, P_DEPTH0, P_GX, P_GY, P_RELIEF_M, P_RELIEF_L, P_MESO_M, P_MESO_L = 0, 1, 2, 3, 4, 5, 6, 7
P_LEDGE_H, P_LEDGE_SPACING, P_LEDGE_L, P_CRUST_T, P_CRUST_L, P_COVER_T, P_NODULE_T, P_PATCH_L = 8, 9, 10, 11, 12, 13, 14, 15
P_RIDGE_A, P_RIDGE_W, P_RIDGE_H, P_THK_MEAN, P_THK_SD, P_THK_L, P_V_CRUST, P_V_SD = 16, 17, 18, 19, 20, 21, 22, 23
P_NODULE_MAX, P_THK_MIN, P_THK_MAX, P_THK_GX, P_THK_GY = 24, 25, 26, 27, 28
N_PARAMS = 29

CRUST, NODULES, SEDIMENT, BURIED = 0, 1, 2, 3


@njit(inline="always")
def _hash01(ix, iy, seed):
    h = (ix * 374761393 + iy * 668265263 + seed * 1442695041) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = (h ^ (h >> 16)) & 0xFFFFFFFF
    return h / 4294967296.0


@njit(inline="always")
def _fade(t):
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


@njit
def vnoise(x, y, seed):
    """Smooth value noise in [-1, 1] on a unit lattice."""
    fx, fy = math.floor(x), math.floor(y)
    ix, iy = np.int64(fx), np.int64(fy)
    u, v = _fade(x - fx), _fade(y - fy)
    a = _hash01(ix, iy, seed)
    b = _hash01(ix + 1, iy, seed)
    c = _hash01(ix, iy + 1, seed)
    d = _hash01(ix + 1, iy + 1, seed)
    return 2.0 * (a + (b - a) * u + (c - a) * v + (a - b - c + d) * u * v) - 1.0


@njit
def fbm(x, y, scale, seed, octaves):
    """Fractal noise of wavelength ``scale`` (m), roughly in [-1, 1]."""
    total, amp, norm, f = 0.0, 1.0, 0.0, 1.0 / scale
    for k in range(octaves):
        total += amp * vnoise(x * f + 17.3 * k, y * f - 9.1 * k, seed + 101 * k)
        norm += amp
        amp *= 0.5
        f *= 2.0
    return total / norm * 1.6


@njit
def _ridge_distance(x, y, p):
    a = p[P_RIDGE_A]
    return -math.sin(a) * x + math.cos(a) * y   # signed distance from the ridge line through the origin


@njit
def patch_fields(x, y, p):
    """(crust field, cover field, nodule field): smooth fields whose thresholds draw the patches."""
    seed = np.int64(p[P_SEED])
    d = _ridge_distance(x, y, p)
    ridge = math.exp(-(d / p[P_RIDGE_W]) ** 2)
    a = fbm(x, y, p[P_PATCH_L], seed + 11, 4) + 0.9 * ridge
    c = fbm(x, y, 0.7 * p[P_PATCH_L], seed + 12, 3)
    n = fbm(x, y, 0.9 * p[P_PATCH_L], seed + 13, 3)
    return a, c, n


@njit
def seafloor_class(x, y, p):
    """True class at a point: CRUST, NODULES (field), SEDIMENT or BURIED (crust under thin sediment)."""
    a, c, n = patch_fields(x, y, p)
    if a > p[P_CRUST_T]:
        if c > p[P_COVER_T]:
            return BURIED
        return CRUST
    if n > p[P_NODULE_T]:
        return NODULES
    return SEDIMENT


@njit
def large_elevation(x, y, p):
    """Elevation (m, negative down) without cm-scale texture: flank, relief, ridge, ledges."""
    seed = np.int64(p[P_SEED])
    z = -(p[P_DEPTH0] + p[P_GX] * x + p[P_GY] * y)
    z += p[P_RELIEF_M] * fbm(x, y, p[P_RELIEF_L], seed + 1, 3)
    z += p[P_MESO_M] * fbm(x, y, p[P_MESO_L], seed + 2, 2)
    d = _ridge_distance(x, y, p)
    z += p[P_RIDGE_H] * math.exp(-(d / (1.5 * p[P_RIDGE_W])) ** 2)
    # ledges: steps of height ~P_LEDGE_H where a smooth field crosses multiples of the spacing;
    # each step rises over 4 % of the spacing, which makes a near-vertical small cliff
    q = (fbm(x, y, p[P_LEDGE_L], seed + 3, 3) + 2.0) / p[P_LEDGE_SPACING]
    k = math.floor(q)
    frac = q - k
    w = 0.04
    t = (frac - (1.0 - w)) / w
    step = k + (_fade(t) if t > 0.0 else 0.0)
    height = p[P_LEDGE_H] * (1.0 + 0.5 * fbm(x, y, 3.0 * p[P_LEDGE_L], seed + 4, 2))
    z += height * step
    return z


@njit
def _nodule_height(x, y, p, density):
    """Height of the nodule dome at (x, y), nodules on a jittered 0.12 m lattice with presence ~ density."""
    seed = np.int64(p[P_SEED]) + 77
    cell = 0.12
    cx, cy = np.int64(math.floor(x / cell)), np.int64(math.floor(y / cell))
    best = 0.0
    for i in range(cx - 1, cx + 2):
        for j in range(cy - 1, cy + 2):
            if _hash01(i, j, seed) > density:
                continue
            px = (i + 0.2 + 0.6 * _hash01(i, j, seed + 1)) * cell
            py = (j + 0.2 + 0.6 * _hash01(i, j, seed + 2)) * cell
            radius = 0.005 + (p[P_NODULE_MAX] / 2 - 0.005) * _hash01(i, j, seed + 3) ** 1.5
            r2 = ((x - px) ** 2 + (y - py) ** 2) / (radius * radius)
            if r2 < 1.0:
                h = 0.8 * radius * math.sqrt(1.0 - r2)
                if h > best:
                    best = h
    return best


@njit
def nodule_density(n, p):
    return min(0.95, 3.0 * (n - p[P_NODULE_T]))


@njit
def surface(x, y, p, out):
    """Elevation and appearance at (x, y). ``out`` = [z, class, reflectance 0-1, on_nodule]."""
    seed = np.int64(p[P_SEED])
    z = large_elevation(x, y, p)
    a, c, n = patch_fields(x, y, p)
    cls = SEDIMENT
    if a > p[P_CRUST_T]:
        cls = BURIED if c > p[P_COVER_T] else CRUST
    elif n > p[P_NODULE_T]:
        cls = NODULES
    on_nodule = 0.0
    if cls == CRUST:
        z += 0.004 * fbm(x, y, 0.03, seed + 21, 2) + 0.006 * fbm(x, y, 0.2, seed + 22, 2)
        crack = abs(fbm(x, y, 1.5, seed + 23, 2))
        if crack < 0.025:
            z -= 0.015 * (1.0 - crack / 0.025)      # cracks between slabs
        slab = fbm(x, y, 0.8, seed + 24, 1)
        if slab > 0.55:
            z += 0.03 * (slab - 0.55) / 0.45        # broken, tilted slabs
        # crust tint varies between patches (age, coating): from dark to a lighter brown
        refl = 0.24 * (1.0 + 0.3 * fbm(x, y, 6.0, seed + 35, 2)) * (1.0 + 0.35 * fbm(x, y, 0.015, seed + 25, 2))
        if crack < 0.025:
            refl *= 0.6
        # a veneer of sediment dust lightens crust in patches: visually ambiguous, acoustically crust
        dust = fbm(x, y, 2.5, seed + 32, 3)
        if dust > 0.2:
            refl += min(1.0, (dust - 0.2) / 0.6) * 0.30 * (1.0 + 0.3 * fbm(x, y, 0.03, seed + 33, 2))
    elif cls == NODULES:
        h = _nodule_height(x, y, p, nodule_density(n, p))
        z += 0.001 * fbm(x, y, 0.05, seed + 26, 2) + h
        if h > 0.0:
            on_nodule = 1.0
            refl = 0.19 * (1.0 + 0.25 * fbm(x, y, 0.01, seed + 27, 2))
        else:
            refl = 0.66 * (1.0 + 0.06 * fbm(x, y, 0.05, seed + 28, 2))
    else:  # sediment, and crust under thin sediment (looks like sediment, a little darker and speckled)
        z += 0.001 * fbm(x, y, 0.05, seed + 29, 2)
        refl = 0.68 * (1.0 + 0.05 * fbm(x, y, 0.06, seed + 30, 2))
        stain = fbm(x, y, 1.8, seed + 34, 3)          # darker, stained or coarser sediment in patches
        if stain > 0.3:
            refl *= 1.0 - 0.4 * min(1.0, (stain - 0.3) / 0.5)
        if cls == BURIED:
            refl *= 0.93 + 0.05 * fbm(x, y, 0.02, seed + 31, 1)
    out[0] = z
    out[1] = cls
    out[2] = refl
    out[3] = on_nodule


@njit
def elevation(x, y, p):
    out = np.empty(4)
    surface(x, y, p, out)
    return out[0]


@njit
def _gauss(i, j, seed):
    """Deterministic standard normal from integers (Box-Muller on two hashes)."""
    u1 = max(_hash01(i, j, seed), 1e-12)
    u2 = _hash01(i, j, seed + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(parallel=True)
def laser_frames(frame_index, vx, vy, vz, heading, roll, shift_x, shift_y, exposure, n_line, spacing_m, decimate,
                 camera_baseline_m, depth_noise_m, palette, p, xyz, rgb, valid):
    """One laser line per frame: points of the 1.5 m swath seen by the camera.

    vx, vy, vz : true vehicle position (local x, y and elevation) per frame
    shift_x, shift_y : logged minus true position (the cloud is georeferenced with logged navigation)
    exposure : per-frame brightness factor (residual of the altitude-dependent colour correction)
    palette : (4, 3) base colours of crust, nodule, sediment ground, buried crust
    xyz, rgb, valid : outputs (frame, n_line // decimate, ...)
    """
    n_frames = len(vx)
    n_out = xyz.shape[1]
    seed = np.int64(p[P_SEED]) + 1000
    half = 0.5 * (n_line - 1) * spacing_m
    for f in prange(n_frames):
        sh, ch = math.sin(heading[f]), math.cos(heading[f])
        fwd_x, fwd_y = sh, ch              # heading clockwise from north
        stb_x, stb_y = ch, -sh
        centre = (vz[f] - large_elevation(vx[f], vy[f], p)) * math.tan(roll[f])
        out = np.empty(4)
        zs = np.empty(n_line)
        refl = np.empty(n_line)
        cls = np.empty(n_line)
        nod = np.empty(n_line)
        us = np.empty(n_line)
        for k in range(n_line):
            u = -half + k * spacing_m + centre
            us[k] = u
            surface(vx[f] + u * stb_x, vy[f] + u * stb_y, p, out)
            zs[k], cls[k], refl[k], nod[k] = out[0], out[1], out[2], out[3]
        # laser shadow in the sheet: walking outward from the centre, a point is lit only if
        # its depression angle from the laser is not larger than that of any nearer point
        lit = np.ones(n_line, np.bool_)
        mid = int(np.argmin(np.abs(us)))
        for direction in (-1, 1):
            best = 1e9
            k = mid
            while 0 <= k < n_line:
                du = abs(us[k]) + 1e-9           # the laser sits at the vehicle, u = 0
                depression = math.atan2(vz[f] - zs[k], du)
                # points farther out with a larger depression angle sit behind a nearer obstacle
                if depression > best + 1e-12:
                    lit[k] = False
                else:
                    best = depression
                k += direction
        for m in range(n_out):
            k = m * decimate
            gx = vx[f] + us[k] * stb_x
            gy = vy[f] + us[k] * stb_y
            ok = lit[k]
            if ok:
                # camera occlusion: the camera sits camera_baseline_m ahead of the laser
                for t in (0.12, 0.3):
                    sx = gx + t * camera_baseline_m * fwd_x
                    sy = gy + t * camera_baseline_m * fwd_y
                    line_z = zs[k] + t * (vz[f] - zs[k])
                    if elevation(sx, sy, p) > line_z:
                        ok = False
                        break
            valid[f, m] = ok
            noise = _gauss(np.int64(frame_index[f]), np.int64(k), seed)
            xyz[f, m, 0] = gx + shift_x[f]
            xyz[f, m, 1] = gy + shift_y[f]
            xyz[f, m, 2] = zs[k] + depth_noise_m * noise
            # LED fall-off across the swath and the colour correction's residual at the edges
            edge = abs(us[k] - centre) / half
            light = exposure[f] * (1.0 - 0.28 * edge ** 3) * (1.0 + 0.05 * _gauss(np.int64(frame_index[f]), np.int64(k), seed + 7))
            c = int(cls[k])
            base = 0 if c == CRUST else (2 if c != NODULES or nod[k] == 0.0 else 1)
            if c == BURIED:
                base = 3
            for ch_ in range(3):
                value = palette[base, ch_] * refl[k] / palette[base, 3] * light
                rgb[f, m, ch_] = min(255.0, max(0.0, value + 3.0 * _gauss(np.int64(frame_index[f]), np.int64(k * 3 + ch_), seed + 11)))


@njit(parallel=True)
def truth_cells(cx, cy, p, cls, thickness_m, v_crust):
    """True class (CRUST/NODULES/SEDIMENT/BURIED), crust thickness and crust sound speed at cell centres."""
    for i in prange(len(cx)):
        cls[i] = seafloor_class(cx[i], cy[i], p)
        thickness_m[i] = crust_thickness(cx[i], cy[i], p)
        v_crust[i] = crust_speed(cx[i], cy[i], p)


@njit
def crust_thickness(x, y, p):
    """Spatially correlated thickness, thicker on steeper and deeper ground, clipped (default 40-114 mm)."""
    seed = np.int64(p[P_SEED])
    h = 0.5
    gx = (large_elevation(x + h, y, p) - large_elevation(x - h, y, p)) / (2 * h)
    gy = (large_elevation(x, y + h, p) - large_elevation(x, y - h, p)) / (2 * h)
    slope_deg = math.degrees(math.atan(math.hypot(gx, gy)))
    depth = -large_elevation(x, y, p)
    t = p[P_THK_MEAN] + p[P_THK_SD] * fbm(x, y, p[P_THK_L], seed + 41, 3)
    t += 0.0006 * (slope_deg - 15.0) + 0.00008 * (depth - p[P_DEPTH0])
    t += p[P_THK_GX] * x + p[P_THK_GY] * y           # a regional trend (0 by default)
    return min(p[P_THK_MAX], max(p[P_THK_MIN], t))


@njit
def crust_speed(x, y, p):
    return p[P_V_CRUST] * (1.0 + p[P_V_SD] * fbm(x, y, 20.0, np.int64(p[P_SEED]) + 51, 2))


@njit(parallel=True)
def beam_ranges(px, py, pz, bx, by, bz, p, r_min, r_max, step, ranges):
    """Range along each beam (probe at local px, py, elevation pz; unit direction b, z up) to the seafloor."""
    for i in prange(len(px)):
        r = r_min
        prev = r
        found = False
        while r <= r_max:
            if pz[i] + r * bz[i] <= elevation(px[i] + r * bx[i], py[i] + r * by[i], p):
                found = True
                break
            prev = r
            r += step
        if not found:
            ranges[i] = np.nan
            continue
        lo, hi = prev, r
        for _ in range(30):
            m = 0.5 * (lo + hi)
            if pz[i] + m * bz[i] <= elevation(px[i] + m * bx[i], py[i] + m * by[i], p):
                hi = m
            else:
                lo = m
        ranges[i] = 0.5 * (lo + hi)


@njit
def add_pulse(trace, delay_samples, amplitude, pulse_f_per_sample, decay_samples, length_samples):
    """Add ``amplitude`` x the exponentially decaying sine pulse starting at a fractional sample delay."""
    start = int(math.ceil(delay_samples))
    stop = min(len(trace), int(delay_samples + length_samples) + 1)
    for k in range(max(start, 0), stop):
        t = k - delay_samples
        if 0.0 <= t < length_samples:
            trace[k] += amplitude * math.exp(-t / decay_samples) * math.sin(2.0 * math.pi * pulse_f_per_sample * t)


@njit(parallel=True)
def echo_traces(tau0_samples, tau1_samples, cls, thickness_m, amp0, amp1, hit_x, hit_y, scatter_seed,
                pulse_f_per_sample, decay_samples, length_samples, inclusion_gain, inclusion_attenuated, traces):
    """Echoes of each ping into ``traces`` (ping, sample), float32, without noise.

    Seafloor echo at tau0, crust/substrate (or buried crust top) at tau1 with
    amplitude amp1 (attenuation already applied), volume scatter and coherent
    inclusions inside crust, diffuse scatter under sediment and nodules, and a
    weak surface multiple at 2 tau0. Inclusions have ``inclusion_gain`` x the seafloor amplitude, attenuated
    with their depth like the interface when ``inclusion_attenuated``.
    """
    n, n_samples = traces.shape
    for i in prange(n):
        trace = np.zeros(n_samples)
        if amp0[i] == 0.0:
            traces[i, :] = 0.0
            continue
        # rough surface: the main return and two weaker neighbours within +-0.5 cm
        add_pulse(trace, tau0_samples[i], amp0[i], pulse_f_per_sample, decay_samples, length_samples)
        for k in range(2):
            jitter = (_hash01(np.int64(i), np.int64(k), scatter_seed) - 0.5) * 13.0
            add_pulse(trace, tau0_samples[i] + jitter, 0.15 * amp0[i] * (_hash01(np.int64(i), np.int64(k + 9), scatter_seed) - 0.5),
                      pulse_f_per_sample, decay_samples, length_samples)
        c = cls[i]
        gap = tau1_samples[i] - tau0_samples[i]
        if c == CRUST:
            add_pulse(trace, tau1_samples[i], amp1[i], pulse_f_per_sample, decay_samples, length_samples)
            for k in range(14):   # volume scatter, attenuated with depth
                frac = _hash01(np.int64(i), np.int64(100 + k), scatter_seed)
                sign = 1.0 if _hash01(np.int64(i), np.int64(200 + k), scatter_seed) > 0.5 else -1.0
                att = 10.0 ** (-2.0 * 1.266 * frac * thickness_m[i] * 100.0 / 20.0)
                add_pulse(trace, tau0_samples[i] + 8.0 + frac * (gap - 8.0), sign * 0.012 * amp0[i] * att,
                          pulse_f_per_sample, decay_samples, length_samples)
            # inclusions: small objects on a 5 cm lattice, so that neighbouring pings see the same one
            ix, iy = np.int64(math.floor(hit_x[i] / 0.05)), np.int64(math.floor(hit_y[i] / 0.05))
            if _hash01(ix, iy, scatter_seed + 5) < 0.12:
                frac = 0.15 + 0.7 * _hash01(ix, iy, scatter_seed + 6)
                gain = inclusion_gain
                if inclusion_attenuated:
                    gain *= 10.0 ** (-2.0 * 1.266 * frac * thickness_m[i] * 100.0 / 20.0)
                add_pulse(trace, tau0_samples[i] + frac * gap, gain * amp0[i], pulse_f_per_sample, decay_samples, length_samples)
        elif c == BURIED:
            add_pulse(trace, tau1_samples[i], amp1[i], pulse_f_per_sample, decay_samples, length_samples)
        if c != CRUST:   # diffuse scatter under sediment and nodules, decaying over ~4 cm
            for k in range(30):
                depth_samples = -55.0 * math.log(max(_hash01(np.int64(i), np.int64(300 + k), scatter_seed), 1e-6))
                sign = 1.0 if _hash01(np.int64(i), np.int64(400 + k), scatter_seed) > 0.5 else -1.0
                add_pulse(trace, tau0_samples[i] + 6.0 + depth_samples, sign * 0.05 * amp0[i] * math.exp(-depth_samples / 80.0),
                          pulse_f_per_sample, decay_samples, length_samples)
        add_pulse(trace, 2.0 * tau0_samples[i], 0.04 * amp0[i], pulse_f_per_sample, decay_samples, length_samples)
        for k in range(n_samples):
            traces[i, k] = trace[k]


@njit(parallel=True)
def surface_many(x, y, p, large_only, out):
    """``surface`` (or only ``large_elevation`` in out[:, 0]) at many local positions; out (n, 4)."""
    for i in prange(len(x)):
        if large_only:
            out[i, 0] = large_elevation(x[i], y[i], p)
        else:
            row = np.empty(4)
            surface(x[i], y[i], p, row)
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = row[0], row[1], row[2], row[3]


@njit(parallel=True)
def sediment_cover(x, y, p, lo, hi, out):
    """Thickness of the thin sediment over buried crust: a smooth field between lo and hi (m)."""
    for i in prange(len(x)):
        f = 0.5 * (1.0 + max(-1.0, min(1.0, fbm(x[i], y[i], 5.0, np.int64(p[P_SEED]) + 61, 2))))
        out[i] = lo + (hi - lo) * f


@njit(parallel=True)
def smooth_field(x, y, p, wavelength_m, seed_offset, out):
    """A smooth field in [0, 1] of the given wavelength at local positions (e.g. interface strength)."""
    for i in prange(len(x)):
        out[i] = 0.5 * (1.0 + max(-1.0, min(1.0, fbm(x[i], y[i], wavelength_m, np.int64(p[P_SEED]) + seed_offset, 2))))
