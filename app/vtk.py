"""ParaView particle snapshots: VTK XML PolyData (.vtp) files and a .pvd time series.

No dependency beyond numpy: the writer emits the XML itself, as ASCII or as inline base64
binary ("binary" format, a UInt64 byte-count header before each array, little-endian).
`read_vtp` parses a file back (xml.etree), so the writer is tested by a round trip.
"""
from __future__ import annotations

import base64
import os
import xml.etree.ElementTree as ET

import numpy as np

from app.output import atomic_write_text

_VTK_TYPES = {np.dtype("<f8"): "Float64", np.dtype("<f4"): "Float32",
              np.dtype("<i4"): "Int32", np.dtype("<i8"): "Int64", np.dtype("<u1"): "UInt8"}
_NP_TYPES = {v: k for k, v in _VTK_TYPES.items()}


def _as_vtk_array(a) -> np.ndarray:
    """A little-endian array of a type VTK names: floats as Float64, integers as Int32
    (Int64 beyond its range), booleans as UInt8."""
    a = np.asarray(a)
    if a.dtype == bool:
        return a.astype("<u1")
    if np.issubdtype(a.dtype, np.floating):
        return a.astype("<f8")
    if np.issubdtype(a.dtype, np.integer):
        if a.size and (a.max() > np.iinfo(np.int32).max or a.min() < np.iinfo(np.int32).min):
            return a.astype("<i8")
        return a.astype("<i4")
    raise TypeError(f"cannot write an array of dtype {a.dtype} to VTK")


def _data_array(name: str, a: np.ndarray, encoding: str) -> str:
    a = _as_vtk_array(a)
    ncomp = 1 if a.ndim == 1 else a.shape[1]
    attrs = f'type="{_VTK_TYPES[a.dtype]}" Name="{name}" NumberOfComponents="{ncomp}"'
    flat = np.ascontiguousarray(a).reshape(-1)
    if encoding == "ascii":
        if a.dtype.kind == "f":
            body = " ".join(repr(float(v)) for v in flat)   # repr: exact round trip
        else:
            body = " ".join(str(int(v)) for v in flat)
        return f'<DataArray {attrs} format="ascii">{body}</DataArray>'
    raw = flat.tobytes()
    blob = base64.b64encode(np.uint64(len(raw)).astype("<u8").tobytes() + raw).decode("ascii")
    return f'<DataArray {attrs} format="binary">{blob}</DataArray>'


def vtp_text(points, point_data: dict, encoding: str = "binary") -> str:
    """The XML of a .vtp file: points (N, 2) or (N, 3) as vertices, with point data
    {name: (N,) or (N, k) array}."""
    if encoding not in ("ascii", "binary"):
        raise ValueError(f"encoding must be 'ascii' or 'binary', got {encoding!r}")
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"points must be (N, 2) or (N, 3), got shape {pts.shape}")
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(n)])
    arrays = []
    for name, a in point_data.items():
        a = np.asarray(a)
        if len(a) != n:
            raise ValueError(f"point data '{name}' has {len(a)} values for {n} points")
        arrays.append(_data_array(name, a, encoding))
    conn = _data_array("connectivity", np.arange(n, dtype=np.int64), encoding)
    offs = _data_array("offsets", np.arange(1, n + 1, dtype=np.int64), encoding)
    return "\n".join([
        '<?xml version="1.0"?>',
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
        "<PolyData>",
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" '
        f'NumberOfStrips="0" NumberOfPolys="0">',
        "<PointData>", *arrays, "</PointData>",
        "<Points>", _data_array("Points", pts, encoding), "</Points>",
        "<Verts>", conn, offs, "</Verts>",
        "</Piece>", "</PolyData>", "</VTKFile>", ""])


def write_vtp(path: str, points, point_data: dict, encoding: str = "binary"):
    """Write a .vtp file (atomically)."""
    atomic_write_text(path, vtp_text(points, point_data, encoding))


def _read_data_array(el, header_dtype="<u8") -> np.ndarray:
    dtype = _NP_TYPES[el.get("type")]
    ncomp = int(el.get("NumberOfComponents", "1"))
    text = (el.text or "").strip()
    if el.get("format") == "ascii":
        a = np.array(text.split(), dtype=np.float64 if dtype.kind == "f" else np.int64).astype(dtype)
    elif el.get("format") == "binary":
        raw = base64.b64decode(text)
        hsize = np.dtype(header_dtype).itemsize
        nbytes = int(np.frombuffer(raw[:hsize], dtype=header_dtype)[0])
        a = np.frombuffer(raw[hsize:hsize + nbytes], dtype=dtype).copy()
    else:
        raise ValueError(f"unsupported DataArray format {el.get('format')!r}")
    return a.reshape(-1, ncomp) if ncomp > 1 else a


def read_vtp(path: str) -> dict:
    """A .vtp file written by write_vtp as {'points': (N, 3), 'verts': connectivity,
    name: array for each point-data array}."""
    root = ET.parse(path).getroot()
    header = {"UInt64": "<u8", "UInt32": "<u4"}[root.get("header_type", "UInt32")]
    piece = root.find("PolyData/Piece")
    out = {"points": _read_data_array(piece.find("Points/DataArray"), header)}
    for el in piece.find("PointData"):
        out[el.get("Name")] = _read_data_array(el, header)
    for el in piece.find("Verts"):
        if el.get("Name") == "connectivity":
            out["verts"] = _read_data_array(el, header)
    n = int(piece.get("NumberOfPoints"))
    if len(out["points"]) != n:
        raise ValueError(f"{path}: {len(out['points'])} points, header says {n}")
    return out


def pvd_text(entries) -> str:
    """A ParaView collection: entries [(t, file relative to the .pvd)]."""
    rows = [f'<DataSet timestep="{float(t)!r}" group="" part="0" file="{f}"/>'
            for t, f in entries]
    return "\n".join(['<?xml version="1.0"?>',
                      '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
                      "<Collection>", *rows, "</Collection>", "</VTKFile>", ""])


def write_pvd(path: str, entries):
    atomic_write_text(path, pvd_text(entries))


def read_pvd(path: str) -> list:
    """[(t, file)] of a .pvd collection."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.find("Collection")]


def particle_point_data(state: dict) -> tuple:
    """Points and point data of a solver state (alive particles only): pressure,
    velocity (3 components, z = 0), density, kind (0 fluid, 1 wall, 2 dummy), free_surface."""
    keep = np.asarray(state["alive"]) == 1
    v = np.asarray(state["v"], dtype=np.float64)[keep]
    data = {"pressure": np.asarray(state["p"], dtype=np.float64)[keep],
            "velocity": np.column_stack([v, np.zeros(len(v))]),
            "density": np.asarray(state["rho"], dtype=np.float64)[keep],
            "kind": np.asarray(state["kind"], dtype=np.int32)[keep],
            "free_surface": np.asarray(state["free_surface"], dtype=np.int32)[keep]}
    return np.asarray(state["x"], dtype=np.float64)[keep], data


class VtkSeries:
    """Particle snapshots as DIR/particles_NNNNNN.vtp plus DIR/particles.pvd, the .pvd
    rewritten after every file so that an unfinished run's series opens too."""

    def __init__(self, directory: str, encoding: str = "binary", name: str = "particles"):
        self.dir, self.encoding, self.name = directory, encoding, name
        os.makedirs(directory, exist_ok=True)
        self.pvd_path = os.path.join(directory, f"{name}.pvd")
        self.entries = read_pvd(self.pvd_path) if os.path.exists(self.pvd_path) else []

    def cut_after(self, t: float):
        """Drop the files after simulated time t (a resumed run goes on from t)."""
        keep = [(tt, f) for tt, f in self.entries if tt <= t + 1e-12]
        for tt, f in self.entries[len(keep):]:
            if os.path.exists(os.path.join(self.dir, f)):
                os.remove(os.path.join(self.dir, f))
        if len(keep) != len(self.entries):
            self.entries = keep
            write_pvd(self.pvd_path, self.entries)

    def write(self, state: dict, t: float) -> str:
        fname = f"{self.name}_{len(self.entries):06d}.vtp"
        pts, data = particle_point_data(state)
        write_vtp(os.path.join(self.dir, fname), pts, data, self.encoding)
        self.entries.append((float(t), fname))
        write_pvd(self.pvd_path, self.entries)
        return fname
