"""Tables designed on the fly, cached by the problem's design digest.

The cache folder is ``$BLENDOPT_CACHE`` when set, else
``$XDG_CACHE_HOME/blendopt`` (``~/.cache/blendopt`` without it). A table's
file name holds the problem's design digest (``Problem.design_digest``: the sections a design reads), the
architecture, the table kind and the blendopt version, so a changed parameter of the design, a new version
or another architecture designs a new table (another start SoC or strategy parameter does not).

An entry is a table in numpy's uncompressed ``.npz`` form (:func:`table_to_npz`: the JSON header of
:meth:`LookupTable.to_dict`, with its ``table_digest``, and the arrays as stored), read about 20 times faster than
the 27 MB JSON of a full urban table (a sweep writes one per task, every table-driven run reads one). An entry
is served only when it passes every check of a table read (:func:`table_from_npz`: a regular file under the size
limit, only the expected members, each stored uncompressed and holding no Python objects, then
:meth:`LookupTable.from_dict`: finite non-negative forces, its table digest recomputed) and of the problem
(:func:`blendopt.strategies.optimal.check_table`: architecture, kind, design digest, axes, regen only where a
motor is, the force balance). One that fails is never served: a :class:`~blendopt.errors.BlendoptWarning`
names the file and what is wrong, and the table is designed again and written over it. Writes are atomic
(a temporary file renamed into place), so processes designing the same table at once each leave a whole file
(the same bytes: a design is deterministic) and a reader never sees half of one.

:func:`provider` is the ``blendopt.table_providers`` entry point the
table-driven strategies call (:func:`blendopt.strategies.optimal.table_for`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
import zipfile
from pathlib import Path

import numpy as np

from blendopt._version import __version__
from blendopt.errors import BlendoptError, BlendoptWarning
from blendopt.io import FileLimitError, read_bytes_limited, write_bytes
from blendopt.lut import MAX_JSON_DEPTH, MAX_TABLE_BYTES, LookupTable, verify_table


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    env = os.environ.get("BLENDOPT_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "blendopt"


SUFFIX = ".npz"  # the cache's file format (table_to_npz); earlier versions wrote .json entries, never read now
NPZ_ARRAYS = ("values", "fallback", "feasible", "status_names", "status_codes", "gap_w", "stored_power_w")

DESIGN_REVISION = 18  # bump when the designer's output changes for the same problem and version (11: table_digest; 12: issue 21's rule set and braking-rate axis; 13: node pairs at a cut-off without fade and where an axle's minimum-rate cap crosses the demand, exact ties of two allocations to the front; 14: a final check over 1 N sends its points back to the back-off; 15: meta.backoff.final_retries on every table; 16: a cell whose two margins clash is pinned nearest the reference within their gap; four random points per grid box in each back-off round; no margin on a fallback cell; 17: the pin within the cures' gap (16 as first committed pinned to the K_b line itself), meta.backoff.cells_made_fallback; 18: each back-off round also checks every speed edge's midpoint)


def cache_key(problem, architecture: str, kind: str = "grid") -> str:
    """File stem of a cached table: digest of (design digest, architecture, kind, version, design revision)."""
    key = f"{problem.design_digest}|{architecture}|{kind}|{__version__}|{DESIGN_REVISION}"
    h = hashlib.sha256(key.encode()).hexdigest()[:24]
    return f"{_stem(problem.name)}-{architecture}-{kind}-{h}"


def _stem(name: str) -> str:
    """A problem name as a short, safe part of a file name (any legal problem name: no '/', at most 60 chars)."""
    safe = "".join(c if c.isalnum() or c in "_.-" else "_" for c in str(name)).strip(".") or "problem"
    return safe[:60]


def cached_entry(problem, architecture: str, kind: str = "grid") -> tuple[Path, LookupTable | None, str]:
    """(path, table, reason) of the problem's cache entry: the verified table, or None and why not.

    ``reason`` is ``""`` for a served table, ``"missing"`` when there is no entry, else what is wrong with it.
    """
    from blendopt.strategies.optimal import check_table

    path = cache_dir() / f"{cache_key(problem, architecture, kind)}{SUFFIX}"
    if not os.path.lexists(path):
        return path, None, "missing"
    try:
        table = table_from_npz(path)
        return path, check_table(problem, architecture, table, kind, where=str(path)), ""
    except BlendoptError as exc:
        return path, None, str(exc).removeprefix(f"{path}: ")
    except (OSError, ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError,
            RecursionError, MemoryError) as exc:  # never a crash on every later run: a bad entry is redesigned
        return path, None, f"{type(exc).__name__}: {str(exc)[:80]}"


def cached_table(problem, architecture: str, kind: str = "grid", progress=None, report=None) -> LookupTable:
    """The problem's table from the cache, designed (and cached) when missing or when the entry is bad.

    Parameters
    ----------
    problem : Problem
        With a ``[design]`` section.
    architecture : {'series', 'parallel'}
    kind : {'grid', 'robust'}
    progress : callable, optional
        Passed to :func:`blendopt.design.grid.design_table`.
    report : callable, optional
        ``report(text)`` with one line saying whether the table came from the cache or is being designed
        (the CLI prints it on stderr).

    Warns
    -----
    BlendoptWarning
        A cache entry that failed verification (the file and the reason): it is designed again.
    """
    from blendopt.design.grid import design_table, grid_size

    path, table, reason = cached_entry(problem, architecture, kind)
    what = f"the {architecture} {kind} table of {problem.name}"
    if table is not None:
        if report:
            report(f"{what} from the cache ({path})")
        return table
    if reason != "missing":
        warnings.warn(f"{path}: a bad table cache entry ({reason}); not served, designed again", BlendoptWarning,
                      stacklevel=2)
    if report:
        report(f"designing {what} ({grid_size(problem, architecture, kind):,} grid points; cached as {path})")
    table = design_table(problem, architecture, kind, progress=progress)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, table_to_npz(table))
    except OSError as exc:
        raise BlendoptError(f"{path}: the table cache cannot be written ({exc.strerror}); "
                            f"set BLENDOPT_CACHE to a writable folder") from None
    return table


def provider(problem, architecture: str, kind: str = "grid") -> LookupTable:
    """The ``blendopt.table_providers`` entry point: the cached table of an architecture (grid by default)."""
    return cached_table(problem, architecture, kind)


def table_to_npz(table: LookupTable) -> bytes:
    """A table as an uncompressed ``.npz``: ``header`` (the UTF-8 JSON of :meth:`LookupTable.to_dict` without its
    arrays, ``table_digest`` included) and the arrays of :data:`NPZ_ARRAYS` as the table holds them (NaN where
    a cell has no gap; the status as its distinct strings and a code per cell). The table is verified first, as
    for JSON."""
    verify_table(table, "lookup table")  # as to_dict: a table with an impossible value is never written
    doc = table._header()  # the header of to_dict (axes, outputs, meta), its digest and version
    doc["table_digest"] = table.digest()
    doc["blendopt_version"] = table.meta.get("blendopt_version", __version__)
    names, codes = np.unique(table.status.astype(str), return_inverse=True)
    buf = io.BytesIO()
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    np.savez(buf, header=np.frombuffer(text, dtype=np.uint8),
             values=table.values, fallback=table.fallback, feasible=table.feasible,
             status_names=names, status_codes=codes.reshape(table.status.shape).astype(np.uint32),
             gap_w=table.gap_w, stored_power_w=table.stored_power_w)
    return buf.getvalue()


def table_from_npz(path) -> LookupTable:
    """Read and verify a cache entry written by :func:`table_to_npz` (a one-line error for a bad file).

    A regular file of at most :data:`~blendopt.lut.MAX_TABLE_BYTES`; a zip (from its first byte) holding exactly
    the members ``header.npy`` and one per :data:`NPZ_ARRAYS`, each stored uncompressed (no zip bomb), each a
    ``.npy`` whose declared shape fits in its stored size (numpy would allocate the declared size before it reads)
    and holding no Python objects (no pickle); the header JSON at most :data:`~blendopt.lut.MAX_JSON_DEPTH`
    deep without integers of over 30 digits, as a ``lut.json``; then every check of
    :meth:`LookupTable.from_dict`, its table digest required and recomputed.
    """
    from blendopt.lut import _bounded_int, _depth

    name = str(path) if len(str(path)) <= 200 else str(path)[:197] + "..."

    def bad(why: str) -> BlendoptError:
        return BlendoptError(f"{name}: not a blendopt table cache entry ({why})")

    try:
        raw = read_bytes_limited(path, MAX_TABLE_BYTES)
    except FileLimitError as exc:
        raise BlendoptError(f"{name}: {exc.reason}") from None
    want = {f"{k}.npy" for k in ("header", *NPZ_ARRAYS)}
    try:
        if raw[:4] != b"PK\x03\x04":
            raise bad("not a zip from its first byte")
        arrays = {}
        with zipfile.ZipFile(io.BytesIO(raw)) as zf:
            infos = zf.infolist()
            names = {i.filename for i in infos}
            if names != want or len(infos) != len(want):
                raise bad(f"members {sorted(names)[:8]}, expected {sorted(want)}")
            for info in infos:
                if info.compress_type != zipfile.ZIP_STORED or info.file_size > len(raw):
                    raise bad("a compressed member")
                with zf.open(info) as f:
                    version = np.lib.format.read_magic(f)
                    if version not in ((1, 0), (2, 0)):
                        raise bad(f"{info.filename}: .npy version {version}")
                    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                                   else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read_header(f)
                    if dtype.hasobject:
                        raise bad(f"{info.filename}: Python objects (pickled data)")
                    if int(np.prod(shape, dtype=np.float64)) * dtype.itemsize > info.file_size:
                        raise bad(f"{info.filename}: a shape {shape} larger than the member holds")
                    f.seek(0)
                    arrays[info.filename[:-4]] = np.lib.format.read_array(f, allow_pickle=False)
        text = arrays.pop("header")
        if text.dtype != np.uint8 or text.ndim != 1:
            raise bad("its header is not UTF-8 bytes")
        header = json.loads(text.tobytes().decode("utf-8"), parse_int=_bounded_int)
        if not isinstance(header, dict):
            raise bad("its header is not a JSON object")
        if _depth(header, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
            raise bad(f"its header nested more than {MAX_JSON_DEPTH} deep")
        names, codes = arrays.pop("status_names"), arrays.pop("status_codes")
        if names.dtype.kind != "U" or names.ndim != 1 or codes.dtype.kind != "u" or (
                codes.size and codes.max() >= names.size):
            raise BlendoptError(f"{name}: status: expected a solver status (a string) per cell")
        doc = {**header, **arrays, "status": names.astype(object)[codes]}
        return LookupTable.from_dict(doc, name, require_digest=True)
    except BlendoptError:
        raise
    except RecursionError:
        raise bad(f"nested more than {MAX_JSON_DEPTH} deep") from None
    except MemoryError:
        raise bad("larger than memory") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError, UnicodeDecodeError, TypeError,
            AttributeError, IndexError, OverflowError) as exc:
        raise bad(f"{type(exc).__name__}: {str(exc)[:80]}") from None
