"""Checks before a run allocates or writes anything: its size against this machine's memory,
its output folder (creatable, writable, room on the disk), and a lock so that two runs never
write into one folder at once.  Each refusal is a SettingError (exit 2) that names the
setting or path and says how to go on."""
from __future__ import annotations

import errno
import os
import shutil

from scenes.base import SettingError

LOCK_FILE = ".isph.lock"
FIXED_BYTES = 200 * 2 ** 20        # Taichi's runtime and compiled kernels, measured ~130 MiB
SNAPSHOT_BYTES_PER_PARTICLE = 51   # x, y, u, v, p, rho (f64), kind, free_surface, alive (i8)
PROBE_FACTORS = (16, 8, 4, 2, 1)   # spacings (times the finer of dx and the default) to count at


def available_memory():
    """(bytes, where the figure comes from): MemAvailable of /proc/meminfo, else the
    physical memory; (None, reason) where neither can be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024, "MemAvailable in /proc/meminfo"
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "free physical pages"
    except (ValueError, OSError, AttributeError):
        return None, "unknown"


def estimate_particles(scene, s: dict):
    """The particle count the settings s would build, without building it: the scene's
    particles counted at a coarser spacing (16, 8, 4, 2 or 1 times max(dx, the default
    dx), the coarsest the scene accepts), fluid scaled by (probe/dx)^2, walls and dummies by
    probe/dx.  Returns {"n", "fluid", "boundary", "probe_dx"} or None if no probe builds."""
    dx = float(s["dx"])
    base = max(dx, float(scene.defaults()["dx"]))
    for f in PROBE_FACTORS:
        probe = base * f
        try:
            sp = scene.resolve({**s, "dx": probe})
            ps = scene.particles(sp)
        except (SettingError, ValueError):
            continue
        k = probe / dx
        fluid = ps.count(0) * k * k
        boundary = (ps.n - ps.count(0)) * k
        return {"n": int(fluid + boundary), "fluid": int(fluid), "boundary": int(boundary),
                "probe_dx": probe}
    return None


def solver_bytes(n: int, s: dict) -> int:
    """Memory of a solver of n particles with settings s (its fields plus Taichi's own)."""
    from kernels.capacity import DEFAULT_MAX_NEIGHBOURS, DEFAULT_SKIN_OVER_DX, \
        field_bytes_per_particle
    per = field_bytes_per_particle(s["h_over_dx"], s.get("skin_over_dx", DEFAULT_SKIN_OVER_DX),
                                   s.get("max_neighbours", DEFAULT_MAX_NEIGHBOURS),
                                   s.get("precision", "f64"))
    return int(1.1 * per * n) + FIXED_BYTES


def _size(b):
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(b) < 1000 or unit == "PB":
            return f"{b:.3g} {unit}"
        b /= 1000.0


def _culprits(scene, s):
    """The settings that make a run big: dx below its default, geometry above its default."""
    d = scene.defaults()
    out = []
    if s["dx"] < d["dx"]:
        out.append(f"dx = {s['dx']:g} (default {d['dx']:g})")
    for k in scene.settings:
        v, v0 = s.get(k), d.get(k)
        if isinstance(v, (int, float)) and isinstance(v0, (int, float)) and \
                not isinstance(v, bool) and v0 and v > v0:
            out.append(f"{k} = {v:g} (default {v0:g})")
    return out or [f"dx = {s['dx']:g}"]


def check_size(scene, s: dict, allow_large: bool = False, memory=None):
    """Refuse settings whose solver would not fit in this machine's available memory.
    Returns the estimate (None where it cannot be made); `memory` overrides the machine's
    figure (tests)."""
    est = estimate_particles(scene, s)
    if est is None or allow_large:
        return est
    need = solver_bytes(est["n"], s)
    avail, source = (memory, "given") if memory is not None else available_memory()
    est["bytes"] = need
    if avail is not None and need > 0.8 * avail:
        raise SettingError(
            f"{', '.join(_culprits(scene, s))} would build about {est['n']:.3g} particles "
            f"({est['fluid']:.3g} fluid), about {_size(need)} of solver memory; this machine "
            f"has {_size(avail)} available ({source}), and a run may take 80 % of it. "
            f"Use a larger dx, or pass --allow-large to try anyway.")
    return est


class RunLock:
    """An exclusive lock (flock) on OUT/.isph.lock, held while a run writes into OUT; a
    second run into the same folder is refused instead of interleaving its files."""

    def __init__(self, out_dir: str):
        self.path = os.path.join(out_dir, LOCK_FILE)
        self.f = None
        try:
            import fcntl
        except ImportError:            # no flock (Windows): no lock
            return
        f = open(self.path, "a+")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            pid = f.read().strip() or "?"
            f.close()
            raise SettingError(f"--out {out_dir}: another isph run (pid {pid}) is writing "
                               f"into this folder; wait for it to end, or choose another --out")
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        self.f = f

    def release(self):
        if self.f is not None:
            self.f.close()             # closing the file drops the flock
            self.f = None


def _first_file_on_path(path):
    """The first existing component of `path` that is not a folder (a file in the way)."""
    p = os.path.abspath(path)
    parts = []
    while p and p != os.path.dirname(p):
        parts.append(p)
        p = os.path.dirname(p)
    for q in reversed(parts):
        if os.path.exists(q) and not os.path.isdir(q):
            return q
        if not os.path.exists(q):
            return None
    return None


def make_out_dir(out_dir: str):
    """Create the output folder, or say in one line why it cannot be."""
    try:
        os.makedirs(out_dir, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = _first_file_on_path(out_dir) or out_dir
        raise SettingError(f"--out {out_dir}: cannot create the folder: {blocker} is a file, "
                           f"not a folder; choose another --out")
    except OSError as e:
        raise SettingError(f"--out {out_dir}: cannot create the folder: "
                           f"{e.strerror or e}; choose another --out")


def check_writable(out_dir: str, need_bytes: int | None = None, total_bytes: int | None = None):
    """A test write into the folder, and the free space against what the run needs: refused
    below what one checkpoint and the final state take; a warning below the whole output."""
    probe = os.path.join(out_dir, ".isph-write-test")
    try:
        with open(probe, "w") as f:
            f.write("x" * 4096)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        why = "the disk is full" if e.errno in (errno.ENOSPC, errno.EDQUOT) else (e.strerror or str(e))
        raise SettingError(f"--out {out_dir}: cannot write into the folder ({why}); "
                           f"choose another --out or free space")
    finally:
        try:
            os.remove(probe)
        except OSError:
            pass
    free = shutil.disk_usage(out_dir).free
    if need_bytes is not None and free < need_bytes:
        raise SettingError(f"--out {out_dir}: {_size(free)} free on its disk, and the run "
                           f"needs at least {_size(need_bytes)} (a checkpoint and the final "
                           f"state); free space or choose another --out")
    if total_bytes is not None and free < total_bytes:
        return (f"isph: warning: {_size(free)} free on the disk of {out_dir}, and the run's "
                f"snapshots may take about {_size(total_bytes)}; if the disk fills the run stops "
                f"with its last checkpoint intact")
    return None


def output_bytes(n: int, s: dict):
    """(bytes a checkpoint and the final state take, bytes of the whole output) for n
    particles: snapshots every output_interval to t_end, uncompressed (an upper bound)."""
    one = SNAPSHOT_BYTES_PER_PARTICLE * n
    n_snap = int(s["t_end"] / s["output_interval"]) + 2 if s.get("output_interval") else 2
    return 2 * one + 65536, (n_snap + 2) * one + 65536
