#!/usr/bin/env python3
"""GeoTIFFs written by GDAL (through rasterio), and an independent check of
riskplan's resampling of them.

    geotiff_oracle.py write DIR
        writes wgs84.tif (EPSG:4326, float32 risks, nodata), utm.tif
        (EPSG:32632, float32 risks, nodata), utm_south.tif (EPSG:32756,
        PixelIsPoint, float64), density.tif (EPSG:32632, uint16 people per
        km², nodata), density_f32.tif (float32 people per km², nodata 1e30), antimeridian.tif
        (EPSG:4326 from 179.995°E past 180°E), rgb.tif (3 bands), mercator.tif (EPSG:3857): all seeded.

    geotiff_oracle.py check TIF MAP.json [--risk-model density:area=A,failure=P,shelter=S]
        recomputes every grid cell of MAP.json from TIF with GDAL/PROJ's
        transforms (the cell's corners on the local tangent plane, an
        ellipsoidal orthographic projection centred on the map's origin,
        to the raster's CRS, to pixels) and exits 1 naming the cells that
        differ. A cell must hold the largest risk of the pixels its corners'
        bounding box overlaps, 1 when that box leaves the raster or holds
        nodata; cells whose box edge lies within 1e-3 pixels of a pixel edge
        may take either neighbour's answer.
"""

import json
import math
import sys

import numpy as np
import rasterio
from rasterio.crs import CRS
from rasterio.transform import from_origin
from rasterio.warp import transform as warp

TOL = 1e-3


def write(d):
    rng = np.random.default_rng(2026)

    def risky(h, w, blocked=0.08):
        r = rng.uniform(0.0, 0.002, (h, w)).astype(np.float32)
        r[rng.random((h, w)) < blocked] = 1.0
        r[:4, :4] = 0.0  # free corners for a route
        r[-4:, -4:] = 0.0
        return r

    def save(name, data, crs, transform, nodata=None, **kw):
        count = 1 if data.ndim == 2 else data.shape[0]
        with rasterio.open(f"{d}/{name}", "w", driver="GTiff", width=data.shape[-1], height=data.shape[-2],
                           count=count, dtype=data.dtype, crs=crs, transform=transform, nodata=nodata, **kw) as f:
            f.write(data if count > 1 else data[None])

    r = risky(30, 40)
    r[10, 12] = r[20, 30] = -9999.0
    save("wgs84.tif", r, "EPSG:4326", from_origin(8.5400, 47.3800, 0.00020, 0.00015), nodata=-9999.0)
    r = risky(40, 50)
    r[5, 40] = r[33, 7] = -1.0
    save("utm.tif", r, "EPSG:32632", from_origin(465000.0, 5247000.0, 10.0, 10.0), nodata=-1.0)
    r = risky(24, 36).astype(np.float64)
    save("utm_south.tif", r, "EPSG:32756", from_origin(334000.0, 6252000.0, 20.0, 20.0), AREA_OR_POINT="Point")
    dens = rng.integers(0, 3000, (32, 32)).astype(np.uint16)
    dens[:4, :4] = 0
    dens[-4:, -4:] = 0
    dens[16, 16] = 65535
    save("density.tif", dens, "EPSG:32632", from_origin(466000.0, 5246000.0, 25.0, 25.0), nodata=65535)
    densf = rng.uniform(0, 3000, (32, 32)).astype(np.float32)
    densf[10:13, 10:13] = np.float32(1e30)
    save("density_f32.tif", densf, "EPSG:32632", from_origin(466000.0, 5246000.0, 25.0, 25.0), nodata=1e30)
    # Fiji: EPSG:4326 past 180°E (x from 179.995 to 180.005), read there rather than blocked.
    save("antimeridian.tif", risky(40, 50), "EPSG:4326", from_origin(179.995, -17.0, 0.0002, 0.0002))
    save("rgb.tif", np.zeros((3, 8, 8), np.uint8), "EPSG:4326", from_origin(8.54, 47.38, 0.0002, 0.0002))
    save("mercator.tif", np.zeros((8, 8), np.float32), "EPSG:3857", from_origin(950000.0, 6000000.0, 10.0, 10.0))


def risk_of(model, v):
    if model is None:
        return float(v)
    rho = v / 1e6
    return min(model["failure"] * -math.expm1(-rho * model["area"] * (1 - model["shelter"])), 0.999999)


def parse_model(s):
    if s is None or s == "direct":
        return None
    m = {"area": 8.0, "failure": 1e-3, "shelter": 0.0}
    rest = s[len("density"):].lstrip(":")
    for part in filter(None, rest.split(",")):
        k, v = part.split("=")
        m[k] = float(v)
    return m


def check(tif, map_path, model):
    with rasterio.open(tif) as src:
        band = src.read(1).astype(np.float64)
        # GDAL's own nodata mask: it compares nodata in the band's type (float32's 1e30 is not f64's).
        mask = src.read_masks(1)
        crs, inv = src.crs, ~src.transform
        H, W = band.shape
    m = json.load(open(map_path))
    lat0, lon0, c = m["origin"]["lat"], m["origin"]["lon"], m["cell_size_m"]
    gw, gh = m["width"], m["height"]
    risk = np.array(m["risk"], dtype=np.float64)
    plane = CRS.from_proj4(f"+proj=ortho +lat_0={lat0!r} +lon_0={lon0!r} +ellps=WGS84 +units=m +no_defs")
    xs = [x * c for y in range(gh + 1) for x in range(gw + 1)]
    ys = [-y * c for y in range(gh + 1) for x in range(gw + 1)]
    mx, my = warp(plane, crs, xs, ys)
    if crs.is_geographic:
        # Longitudes within half a turn of the raster's west edge (a raster may run past 180°E).
        x0 = src.transform.c
        mx = [x0 + ((a - x0 + 180.0) % 360.0) - 180.0 for a in mx]
    px = np.empty((gh + 1, gw + 1))
    py = np.empty((gh + 1, gw + 1))
    for k, (a, b) in enumerate(zip(mx, my)):
        i, j = inv * (a, b)
        px[k // (gw + 1), k % (gw + 1)] = i
        py[k // (gw + 1), k % (gw + 1)] = j
    pixel_risk = np.vectorize(lambda v: risk_of(model, v))(band)
    bad_px = np.isnan(band) | (mask == 0)

    def value(i0, i1, j0, j1):
        i0, i1, j0, j1 = math.floor(i0), math.ceil(i1), math.floor(j0), math.ceil(j1)
        if i0 < 0 or j0 < 0 or i1 > W or j1 > H:
            return 1.0
        i1, j1 = max(i1, i0 + 1), max(j1, j0 + 1)
        if bad_px[j0:j1, i0:i1].any():
            return 1.0
        return float(pixel_risk[j0:j1, i0:i1].max())

    wrong = []
    for y in range(gh):
        for x in range(gw):
            ci = [px[y, x], px[y, x + 1], px[y + 1, x], px[y + 1, x + 1]]
            cj = [py[y, x], py[y, x + 1], py[y + 1, x], py[y + 1, x + 1]]
            lo = value(min(ci) + TOL, max(ci) - TOL, min(cj) + TOL, max(cj) - TOL)
            hi = value(min(ci) - TOL, max(ci) + TOL, min(cj) - TOL, max(cj) + TOL)
            got = risk[y, x]
            if not (min(lo, hi) - 1e-6 <= got <= max(lo, hi) + 1e-6):
                wrong.append(f"cell ({x}, {y}): riskplan {got}, GDAL {lo} .. {hi}")
    # The grid covers the raster: its corners land inside the grid (within a cell).
    corners = [(0, 0), (W, 0), (0, H), (W, H)]
    fx, fy = warp(crs, plane, *zip(*[src_xy for src_xy in (~inv * p for p in corners)]))
    for e, n in zip(fx, fy):
        gx, gy = e / c, -n / c
        if not (-1 <= gx <= gw + 1 and -1 <= gy <= gh + 1):
            wrong.append(f"raster corner at grid ({gx:.2f}, {gy:.2f}) is outside the {gw} x {gh} grid")
    blocked = int((risk >= 1).sum())
    print(f"{tif}: {gw} x {gh} cells of {c:.3f} m checked against GDAL {rasterio.__gdal_version__}, "
          f"{blocked} blocked, {len(wrong)} differ")
    for w in wrong[:20]:
        print("  " + w)
    return 1 if wrong else 0


if __name__ == "__main__":
    if sys.argv[1] == "write":
        write(sys.argv[2])
    elif sys.argv[1] == "check":
        model = parse_model(sys.argv[5]) if len(sys.argv) > 5 and sys.argv[4] == "--risk-model" else None
        sys.exit(check(sys.argv[2], sys.argv[3], model))
    else:
        sys.exit(__doc__)
