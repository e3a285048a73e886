"""Readers of bathymetry files, each returning a :class:`~bathyplan.world.bathymetry.Bathymetry`.

Supported: BAG (HDF5, read with h5py, no GDAL needed), GeoTIFF (rasterio), netCDF and GMT grids
(xarray), XYZ/CSV point clouds (binned onto a grid of a chosen cell size) and NumPy ``.npy``/
``.npz`` arrays (with an explicit cell size). Every reader turns a missing, corrupt or unusable
file into a :class:`~bathyplan.errors.DataError` with a one-line reason.
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bathyplan.errors import DataError
from bathyplan.world.bathymetry import Bathymetry, GeoReference

BAG_NODATA = 1.0e6
_XML_NS = {
    "gmd": "http://www.isotc211.org/2005/gmd",
    "gco": "http://www.isotc211.org/2005/gco",
    "gml": "http://www.opengis.net/gml/3.2",
    "gml31": "http://www.opengis.net/gml",
}


def load_bathymetry(
    path: str | Path, cell_size: float | None = None, positive_down: bool = False
) -> Bathymetry:
    """Read any supported bathymetry file, choosing the reader by the file's extension.

    Args:
        path: the file.
        cell_size: grid cell size in m; required for XYZ/CSV and for arrays that do not carry it.
        positive_down: the file holds depths (positive down) rather than elevations. GeoTIFF,
            XYZ/CSV and NumPy do not say, and are read as elevations without it (with a note
            on stderr when no value is negative); for netCDF it forces what is otherwise
            inferred from the variable (with a note); BAG (elevations) and S-102 (depths) say
            so by specification, and the flag overrides BAG's with a note.

    Raises:
        DataError: the file is missing, of an unknown format, corrupt, or lacks what is needed.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"bathymetry file not found: {path}")
    suffix = path.suffix.lower()
    readers: dict[str, Callable[[], Bathymetry]] = {
        ".bag": lambda: _spec_elevation(load_bag(path), positive_down, path),
        ".h5": lambda: _spec_depth(load_s102(path), positive_down, path),
        ".hdf5": lambda: _spec_depth(load_s102(path), positive_down, path),
        ".tif": lambda: _unspecified_sign(load_geotiff(path), positive_down, path),
        ".tiff": lambda: _unspecified_sign(load_geotiff(path), positive_down, path),
        ".nc": lambda: load_netcdf(path, positive_down),
        ".nc4": lambda: load_netcdf(path, positive_down),
        ".grd": lambda: load_netcdf(path, positive_down),
        ".xyz": lambda: _unspecified_sign(
            load_xyz(path, _need_cell_size(cell_size, path)), positive_down, path),
        ".csv": lambda: _unspecified_sign(
            load_xyz(path, _need_cell_size(cell_size, path)), positive_down, path),
        ".txt": lambda: _unspecified_sign(
            load_xyz(path, _need_cell_size(cell_size, path)), positive_down, path),
        ".npy": lambda: _unspecified_sign(load_numpy(path, cell_size), positive_down, path),
        ".npz": lambda: _unspecified_sign(load_numpy(path, cell_size), positive_down, path),
    }
    if suffix not in readers:
        known = ", ".join(sorted(readers))
        raise DataError(f"{path}: unknown bathymetry format {suffix or '(no extension)'!r}; "
                        f"supported: {known}")
    return readers[suffix]()


def _negated(bathymetry: Bathymetry) -> Bathymetry:
    return Bathymetry(-bathymetry.elevation, bathymetry.cell_size, bathymetry.georef,
                      name=bathymetry.name)


def _unspecified_sign(bathymetry: Bathymetry, positive_down: bool, path: Path) -> Bathymetry:
    """Formats that do not say whether they hold elevations or depths (GeoTIFF, XYZ, NumPy):
    elevations (positive up) unless ``positive_down``; a grid with no negative value is said on
    stderr, since a seabed above its datum is rarer than a file of depths."""
    if positive_down:
        return _negated(bathymetry)
    values = bathymetry.elevation[np.isfinite(bathymetry.elevation)]
    if values.size and values.min() >= 0.0 and values.max() > 0.0:
        print(f"bathyplan: {path.name}: no value is negative; read as elevations (positive up, "
              f"the seabed above its datum). If they are depths, pass --depth-positive-down.",
              file=sys.stderr)
    return bathymetry


def _spec_elevation(bathymetry: Bathymetry, positive_down: bool, path: Path) -> Bathymetry:
    """BAG stores elevations (positive up) by its specification; ``positive_down`` overrides it,
    with a note."""
    if not positive_down:
        return bathymetry
    print(f"bathyplan: {path.name}: BAG stores elevations (positive up) by its specification; "
          f"negated as --depth-positive-down asks.", file=sys.stderr)
    return _negated(bathymetry)


def _spec_depth(bathymetry: Bathymetry, positive_down: bool, path: Path) -> Bathymetry:
    """S-102 stores depths (positive down) by its specification, already read as such."""
    if positive_down:
        print(f"bathyplan: {path.name}: S-102 stores depths (positive down) by its specification; "
              f"--depth-positive-down changes nothing.", file=sys.stderr)
    return bathymetry


def _need_cell_size(cell_size: float | None, path: Path) -> float:
    if cell_size is None:
        raise DataError(f"{path}: a point cloud needs a grid cell size (--cell-size METRES)")
    if not (np.isfinite(cell_size) and cell_size > 0):
        raise DataError(f"cell size must be positive, got {cell_size!r}")
    return float(cell_size)


# --- BAG ------------------------------------------------------------------------------------
def load_bag(path: str | Path) -> Bathymetry:
    """Read a BAG file's elevation layer and georeference with h5py.

    The elevation dataset stores row 0 at the south edge, which is already our order. The
    georeference comes from the ISO 19115 XML in ``BAG_root/metadata``: the corner points give the
    south-west cell centre, the dimension resolution the cell size, the reference system the CRS.
    """
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as bag:
            if "BAG_root/elevation" not in bag:
                raise DataError(f"{path}: not a BAG file (no BAG_root/elevation)")
            elevation = np.asarray(bag["BAG_root/elevation"][()], dtype=np.float32)
            if "BAG_root/varres_refinements" in bag:
                print(f"bathyplan: {path.name} is a variable-resolution BAG: its base grid is "
                      f"used, its refinements are not", file=sys.stderr)
            metadata = bag["BAG_root/metadata"][()] if "BAG_root/metadata" in bag else None
    except DataError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(f"{path}: cannot read as BAG/HDF5 ({exc})") from None
    if metadata is None:
        raise DataError(f"{path}: BAG without metadata: no georeference")
    xml_text = _bag_xml(metadata)
    sw_east, sw_north, cell_size, crs = _parse_bag_metadata(xml_text, path)
    elevation[elevation >= BAG_NODATA * 0.99] = np.nan
    georef = GeoReference(sw_east - cell_size / 2, sw_north - cell_size / 2, crs)
    return Bathymetry(elevation, cell_size, georef, name=path.stem)


def _bag_xml(metadata: np.ndarray) -> str:
    raw = np.asarray(metadata)
    data = b"".join(raw.ravel().tolist()) if raw.dtype.kind == "S" else raw.tobytes()
    return data.decode("utf-8", errors="replace").rstrip("\x00")


def _parse_bag_metadata(xml_text: str, path: Path) -> tuple[float, float, float, str | None]:
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise DataError(f"{path}: BAG metadata is not valid XML ({exc})") from None
    if _local(root.tag) == "MD_Metadata" and root.tag.startswith("{" + _SMXML):
        return _parse_smxml(root, path)
    coords = None
    for ns in ("gml", "gml31"):
        node = root.find(f".//gmd:cornerPoints//{ns}:coordinates", _XML_NS)
        if node is not None and node.text:
            coords = node.text
            break
    if coords is None:
        raise DataError(f"{path}: BAG metadata has no corner points")
    try:
        sw = [float(v) for v in coords.split()[0].split(",")]
    except ValueError:
        raise DataError(f"{path}: unreadable BAG corner points {coords!r}") from None
    resolutions = [
        float(node.text)
        for node in root.findall(".//gmd:axisDimensionProperties//gmd:resolution/gco:Measure",
                                 _XML_NS)
        if node.text
    ]
    if not resolutions:
        raise DataError(f"{path}: BAG metadata has no grid resolution")
    if max(resolutions) - min(resolutions) > 1e-9 * max(resolutions):
        raise DataError(f"{path}: non-square BAG cells {resolutions} are not supported")
    crs = None
    for ident in root.findall(".//gmd:referenceSystemInfo//gmd:RS_Identifier", _XML_NS):
        code = ident.find("gmd:code/gco:CharacterString", _XML_NS)
        space = ident.find("gmd:codeSpace/gco:CharacterString", _XML_NS)
        if code is None or not code.text:
            continue
        text, kind = code.text.strip(), (space.text or "").strip().upper() if space is not None else ""
        if kind == "EPSG" and text.isdigit():
            crs = f"EPSG:{text}"
            break
        if text.startswith(("PROJCS", "PROJCRS", "GEOGCS", "COMPD_CS")):
            crs = text
            break
    return sw[0], sw[1], resolutions[0], crs


_SMXML = "http://metadata.dgiwg.org/smXML"
_UTM_DATUMS = {"WGS84": (32600, 32700), "WGS 84": (32600, 32700), "NAD83": (26900, None),
               "NAD 83": (26900, None)}


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(node: ET.Element, *names: str) -> list[ET.Element]:
    """Descendants along a path of local names (namespaces ignored: BAG 1.x files mix a
    prefixed smXML schema with unprefixed elements)."""
    found = [node]
    for name in names:
        found = [c for n in found for c in n.iter() if c is not n and _local(c.tag) == name]
    return found


def _parse_smxml(root: ET.Element, path: Path) -> tuple[float, float, float, str | None]:
    """The georeference of BAG 1.0-1.4 metadata (the ``smXML`` schema, before ISO 19139)."""
    coords = _children(root, "cornerPoints", "coordinates")
    if not coords or not coords[0].text:
        raise DataError(f"{path}: BAG 1.x metadata has no corner points")
    try:
        sw = [float(v) for v in coords[0].text.split()[0].split(",")]
        resolutions = [float(n.text) for n in _children(root, "MD_Dimension", "resolution",
                                                           "value") if n.text]
    except ValueError:
        raise DataError(f"{path}: unreadable BAG 1.x corner points or resolution") from None
    if not resolutions:
        raise DataError(f"{path}: BAG 1.x metadata has no grid resolution")
    if max(resolutions) - min(resolutions) > 1e-9 * max(resolutions):
        raise DataError(f"{path}: non-square BAG cells {resolutions} are not supported")
    return sw[0], sw[1], resolutions[0], _smxml_crs(root, path)


def _smxml_crs(root: ET.Element, path: Path) -> str:
    """An EPSG code from the smXML reference system: a UTM zone and a datum."""
    def text(*names: str) -> str:
        nodes = [n for n in _children(root, "referenceSystemInfo", *names) if n.text]
        return (nodes[0].text or "").strip() if nodes else ""

    projection = text("projection", "code").upper()
    datum = text("datum", "code").upper()
    zone = text("projectionParameters", "zone")
    false_northing = text("projectionParameters", "falseNorthing") or "0"
    if projection != "UTM" or datum not in _UTM_DATUMS or not zone.lstrip("-").isdigit():
        raise DataError(f"{path}: BAG 1.x reference system (projection {projection or '?'}, "
                        f"datum {datum or '?'}, zone {zone or '?'}) cannot be mapped to a CRS; "
                        f"only UTM on WGS84 or NAD83 is known")
    number = abs(int(zone))
    south = int(zone) < 0 or float(false_northing) >= 1e7
    north_base, south_base = _UTM_DATUMS[datum]
    base = south_base if south else north_base
    if not 1 <= number <= 60 or base is None:
        raise DataError(f"{path}: BAG 1.x UTM zone {zone} on {datum} has no EPSG code")
    return f"EPSG:{base + number}"


S102_FILL = 1.0e6


def load_s102(path: str | Path) -> Bathymetry:
    """Read an IHO S-102 bathymetric surface (HDF5, the successor of BAG) with h5py.

    The first ``BathymetryCoverage/BathymetryCoverage.01/Group_001/values`` grid: depths
    (positive down, turned into elevations), row 0 at the grid origin (the south-west node), its
    spacing and origin from the coverage's attributes and the CRS from the root's
    ``horizontalCRS`` (S-102 2.2+) or ``horizontalDatumValue`` (earlier editions) EPSG code. A
    grid in geographic degrees is reprojected to UTM as GeoTIFFs are.
    """
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if "BathymetryCoverage" not in f:
                raise DataError(f"{path}: an HDF5 file but not S-102 (no BathymetryCoverage)")
            coverage = f["BathymetryCoverage/BathymetryCoverage.01"]
            values = coverage["Group_001/values"][()]
            attrs = {k: coverage.attrs[k] for k in coverage.attrs}
            epsg = f.attrs.get("horizontalCRS", f.attrs.get("horizontalDatumValue"))
    except DataError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(f"{path}: cannot read as S-102/HDF5 ({exc})") from None
    try:
        depth = np.asarray(values["depth"] if values.dtype.names else values, dtype=np.float64)
        x0, y0 = float(attrs["gridOriginLongitude"]), float(attrs["gridOriginLatitude"])
        dx, dy = float(attrs["gridSpacingLongitudinal"]), float(attrs["gridSpacingLatitudinal"])
        code = int(np.asarray(epsg).item())
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"{path}: S-102 grid attributes missing or unreadable ({exc})") from None
    depth[(depth >= S102_FILL * 0.99) | ~np.isfinite(depth)] = np.nan
    elevation = -depth  # S-102 depths are positive down
    from rasterio.crs import CRS
    from rasterio.transform import Affine

    crs = CRS.from_epsg(code)
    # Nodes (cell centres) from the south-west origin; as a north-up raster of cells:
    rows = elevation.shape[0]
    transform = Affine(dx, 0.0, x0 - dx / 2, 0.0, -dy, y0 + (rows - 0.5) * dy)
    north_up = elevation[::-1].astype(np.float32)
    if not (_in_ground_metres(crs) and abs(dx - dy) <= 1e-9 * dx):
        north_up, transform, crs = _resample_to_metres(north_up, transform, crs, path)
    cell = float(transform.a)
    origin_north = float(transform.f + transform.e * north_up.shape[0])
    georef = GeoReference(float(transform.c), origin_north, crs.to_wkt())
    return Bathymetry(north_up[::-1], cell, georef, name=path.stem)


# --- GeoTIFF --------------------------------------------------------------------------------
def load_geotiff(path: str | Path) -> Bathymetry:
    """Read band 1 of a GeoTIFF with rasterio (no-data cells become NaN), in true metres.

    A north-up raster of square cells in a metric projected CRS is used as it is. Anything else
    is resampled (rasterio's warp, bilinear) onto square north-up cells: a geographic or
    non-metric CRS (degrees, Web Mercator's stretched metres) to the UTM zone of the grid's
    centre; a south-up, rotated or non-square raster in a metric CRS within that CRS. The cell
    size keeps the source's finest ground resolution. A raster with no CRS is taken as local
    metres (with a note on stderr). What was done is said on stderr.
    """
    import rasterio
    from rasterio.errors import RasterioIOError

    path = Path(path)
    try:
        with rasterio.open(path) as ds:
            band = ds.read(1, masked=True)
            transform, crs = ds.transform, ds.crs
    except RasterioIOError as exc:
        raise DataError(f"{path}: cannot read as GeoTIFF ({exc})") from None
    grid = np.ma.filled(band.astype(np.float32), np.nan)
    if crs is None:
        print(f"bathyplan: {path.name} has no CRS: its coordinates are taken as local metres",
              file=sys.stderr)
    aligned = transform.b == 0 and transform.d == 0 and transform.e < 0
    square = abs(abs(transform.a) - abs(transform.e)) <= 1e-9 * abs(transform.a)
    metric = crs is None or _in_ground_metres(crs)
    if not (aligned and square and metric):
        grid, transform, crs = _resample_to_metres(grid, transform, crs, path)
    elevation = grid[::-1]
    cell = float(transform.a)
    origin_north = float(transform.f + transform.e * grid.shape[0])
    georef = GeoReference(float(transform.c), origin_north, crs.to_wkt() if crs else None)
    return Bathymetry(elevation, cell, georef, name=path.stem)


def _metres_per_unit(crs) -> float | None:
    try:
        return float(crs.linear_units_factor[1])
    except Exception:  # rasterio raises CRSError for CRS without linear units (geographic)
        return None


def _in_ground_metres(crs) -> bool:
    """A projected CRS whose unit is the metre and whose metres are ground metres."""
    return crs.is_projected and _metres_per_unit(crs) == 1.0 and not _is_web_mercator(crs)


def _is_web_mercator(crs) -> bool:
    # Web Mercator's metres are not ground metres (1 / cos(latitude) too long).
    return crs.to_epsg() in (3857, 3785, 900913) or "Pseudo-Mercator" in crs.to_wkt()


def _utm_of(crs, transform, shape: tuple[int, int]):
    """The UTM CRS (WGS 84) of a grid's centre."""
    from rasterio.crs import CRS
    from rasterio.warp import transform as warp_points

    rows, cols = shape
    x, y = transform * (cols / 2.0, rows / 2.0)
    lon, lat = warp_points(crs, CRS.from_epsg(4326), [x], [y])
    zone = int((lon[0] + 180.0) // 6.0) % 60 + 1
    return CRS.from_epsg((32600 if lat[0] >= 0 else 32700) + zone)


def _ground_resolution(transform, source_crs, target_crs, shape: tuple[int, int]) -> float:
    """The finer of a source pixel's two sides at the grid's centre, in target metres."""
    from rasterio.warp import transform as warp_points

    rows, cols = shape
    c, r = cols / 2.0, rows / 2.0
    xs, ys = zip(*(transform * p for p in ((c, r), (c + 1, r), (c, r + 1))), strict=True)
    tx, ty = warp_points(source_crs, target_crs, list(xs), list(ys))
    return float(min(math.hypot(tx[1] - tx[0], ty[1] - ty[0]),
                     math.hypot(tx[2] - tx[0], ty[2] - ty[0])))


def _resample_to_metres(grid: np.ndarray, transform, crs, path: Path):
    """Square north-up cells in true metres (see :func:`load_geotiff`); returns the grid (row 0
    north), its transform and CRS."""
    from rasterio.crs import CRS
    from rasterio.transform import array_bounds, from_origin
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    local = crs is None
    source_crs = CRS.from_epsg(32631) if local else crs  # any metric CRS: an affine resampling
    metric = local or _in_ground_metres(crs)
    target_crs = source_crs if metric else _utm_of(crs, transform, grid.shape)
    rows, cols = grid.shape
    west, south, east, north = array_bounds(rows, cols, transform)
    default, width, height = calculate_default_transform(
        source_crs, target_crs, cols, rows, left=min(west, east), bottom=min(south, north),
        right=max(west, east), top=max(south, north))
    cell = _ground_resolution(transform, source_crs, target_crs, grid.shape)
    bounds_t = (default.c, default.f + default.e * height, default.c + default.a * width,
                default.f)
    width = max(2, int(np.ceil((bounds_t[2] - bounds_t[0]) / cell)))
    height = max(2, int(np.ceil((bounds_t[3] - bounds_t[1]) / cell)))
    target_transform = from_origin(bounds_t[0], bounds_t[3], cell, cell)
    target = np.full((height, width), np.nan, dtype=np.float32)
    reproject(source=grid, destination=target, src_transform=transform, src_crs=source_crs,
              dst_transform=target_transform, dst_crs=target_crs, src_nodata=np.nan,
              dst_nodata=np.nan, resampling=Resampling.bilinear)
    what = ("resampled to square north-up cells" if metric
            else f"reprojected from {crs.to_string()} to {target_crs.to_string()}")
    print(f"bathyplan: {path.name} {what} of {cell:.3g} m", file=sys.stderr)
    return target, target_transform, None if local else target_crs


# --- netCDF / GMT ---------------------------------------------------------------------------
_ELEVATION_NAMES = ("elevation", "z", "depth", "Band1", "height", "topo", "bathymetry")
_X_NAMES = ("x", "lon", "longitude", "easting", "e")
_Y_NAMES = ("y", "lat", "latitude", "northing", "n")


def load_netcdf(path: str | Path, positive_down: bool = False) -> Bathymetry:
    """Read a regular 2-D grid from a netCDF or GMT ``.grd`` file with xarray.

    The grid variable is the first of ``elevation, z, depth, Band1, height, topo, bathymetry``
    found (else the only 2-D variable); coordinates are taken as cell centres. A variable named
    ``depth`` or with ``positive = "down"`` is negated into elevations. The CRS comes from a
    ``crs``/``spatial_ref`` variable's ``crs_wkt`` or ``spatial_ref`` attribute when present.
    """
    import xarray as xr

    path = Path(path)
    try:
        ds = xr.open_dataset(path)
    except Exception as exc:  # xarray raises many types for unreadable files
        raise DataError(f"{path}: cannot read as netCDF ({type(exc).__name__}: {exc})") from None
    with ds:
        var_name = next((n for n in _ELEVATION_NAMES if n in ds.data_vars), None)
        if var_name is None:
            grids = [n for n, v in ds.data_vars.items() if v.ndim == 2]
            if len(grids) != 1:
                raise DataError(f"{path}: cannot tell which variable is the elevation grid")
            var_name = str(grids[0])
        var = ds[var_name]
        if var.ndim != 2:
            raise DataError(f"{path}: variable {var_name!r} is not 2-D")
        ydim, xdim = (str(d) for d in var.dims)
        if ydim.lower() not in _Y_NAMES and xdim.lower() in _Y_NAMES:
            var = var.transpose()
            ydim, xdim = xdim, ydim
        xs = np.asarray(var[xdim].values, dtype=np.float64)
        ys = np.asarray(var[ydim].values, dtype=np.float64)
        values = np.asarray(var.values, dtype=np.float32)
        inferred = var_name == "depth" or str(var.attrs.get("positive", "")).lower() == "down"
        if inferred and not positive_down:
            print(f"bathyplan: {path.name}: {var_name!r} holds depths (positive down), read as "
                  f"elevations", file=sys.stderr)
        positive_down = positive_down or inferred
        crs = None
        for name in ("crs", "spatial_ref"):
            if name in ds.variables:
                attrs = ds[name].attrs
                crs = attrs.get("crs_wkt") or attrs.get("spatial_ref")
                break
    if ys[0] > ys[-1]:
        ys, values = ys[::-1], values[::-1]
    if xs[0] > xs[-1]:
        xs, values = xs[::-1], values[:, ::-1]
    cell = _regular_spacing(xs, path, "x")
    if abs(_regular_spacing(ys, path, "y") - cell) > 1e-6 * cell:
        raise DataError(f"{path}: non-square cells are not supported")
    if positive_down:
        values = -values
    georef = GeoReference(xs[0] - cell / 2, ys[0] - cell / 2, crs)
    return Bathymetry(values, cell, georef, name=path.stem)


def _regular_spacing(coords: np.ndarray, path: Path, axis: str) -> float:
    steps = np.diff(coords)
    if steps.size == 0 or not np.allclose(steps, steps[0], rtol=1e-6, atol=0):
        raise DataError(f"{path}: the {axis} coordinates are not regularly spaced")
    return float(steps[0])


# --- XYZ / CSV ------------------------------------------------------------------------------
def load_xyz(path: str | Path, cell_size: float, positive_down: bool = False) -> Bathymetry:
    """Bin an x, y, z point cloud (projected metres) onto a grid by the mean of each cell.

    Columns may be separated by commas, semicolons, tabs or spaces; a header line is skipped.
    Cells without points are no-data. The grid's south-west corner is the points' minimum
    rounded down to a multiple of the cell size.
    """
    path = Path(path)
    points = _read_points(path)
    if points.shape[0] < 4:
        raise DataError(f"{path}: fewer than 4 points")
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    if positive_down:
        z = -z
    x0 = np.floor(x.min() / cell_size) * cell_size
    y0 = np.floor(y.min() / cell_size) * cell_size
    j = np.floor((x - x0) / cell_size).astype(np.intp)
    i = np.floor((y - y0) / cell_size).astype(np.intp)
    nx, ny = int(j.max()) + 1, int(i.max()) + 1
    if nx * ny > 50_000_000:
        raise DataError(f"{path}: {nx} x {ny} cells at {cell_size} m is too large; "
                        f"choose a larger cell size")
    nx, ny = max(nx, 2), max(ny, 2)
    flat = i * nx + j
    sums = np.bincount(flat, weights=z, minlength=nx * ny)
    counts = np.bincount(flat, minlength=nx * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        grid = np.where(counts > 0, sums / counts, np.nan).reshape(ny, nx)
    return Bathymetry(grid, cell_size, GeoReference(x0, y0, None), name=path.stem)


def _read_points(path: Path) -> np.ndarray:
    try:
        text = path.read_text(errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read as a text point cloud ({exc})") from None
    rows = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.replace(",", " ").replace(";", " ").split()
        try:
            rows.append([float(v) for v in fields[:3]])
        except ValueError:
            if rows:  # a header is allowed only before the data
                raise DataError(f"{path}:{line_no}: not a number in {line!r}") from None
            continue
        if len(rows[-1]) < 3:
            raise DataError(f"{path}:{line_no}: expected x, y, z columns")
    points = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(points).all():
        raise DataError(f"{path}: non-finite coordinates")
    return points


# --- NumPy ----------------------------------------------------------------------------------
def load_numpy(
    path: str | Path, cell_size: float | None = None, positive_down: bool = False
) -> Bathymetry:
    """Read an elevation array from ``.npy`` or ``.npz``, in north-up (image) row order.

    An ``.npz`` holds ``elevation`` (or a single array) and may hold ``cell_size``,
    ``origin_easting``, ``origin_northing`` and ``crs_wkt``; an explicit ``cell_size`` argument
    wins. One of the two must give the cell size.
    """
    path = Path(path)
    meta: dict[str, object] = {}
    try:
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as archive:
                keys = list(archive.keys())
                key = "elevation" if "elevation" in keys else (keys[0] if len(keys) == 1 else None)
                if key is None:
                    raise DataError(f"{path}: no 'elevation' array among {keys}")
                grid = archive[key]
                meta = {k: archive[k].item() for k in keys if k != key and archive[k].size == 1}
                if "crs_wkt" in keys:
                    meta["crs_wkt"] = str(archive["crs_wkt"])
        else:
            grid = np.load(path, allow_pickle=False)
    except DataError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: cannot read as NumPy data ({exc})") from None
    size = cell_size if cell_size is not None else meta.get("cell_size")
    if size is None:
        raise DataError(f"{path}: give the cell size (--cell-size METRES) or store 'cell_size'")
    size = _need_cell_size(float(size), path)  # type: ignore[arg-type]
    grid = np.asarray(grid, dtype=np.float32)[::-1]
    if positive_down:
        grid = -grid
    georef = GeoReference(float(meta.get("origin_easting", 0.0)),  # type: ignore[arg-type]
                          float(meta.get("origin_northing", 0.0)),  # type: ignore[arg-type]
                          meta.get("crs_wkt") or None)  # type: ignore[arg-type]
    return Bathymetry(grid, size, georef, name=path.stem)
