"""The author's published chapter-5 and chapter-6 artifacts, read from a path at run time.

The files come from the author's repositories github ricardodeazambuja/IJCNN2016 and ICONIP2016
(their BaxterArm_VREP_simulation_data/ folders), laid out as ``IJCNN2016/{shape}/`` and
``ICONIP2016/square/``; they are Python-2 pickles and ``.npy`` arrays. They are never copied into
this repository: give their folder with ``--author-data PATH`` or the environment variable
``LSMARM_AUTHOR_DATA``.

Files from outside are read as hostile: every refusal is an :class:`AuthorDataError` (a
``ValueError`` and a ``pickle.UnpicklingError``) whose message starts with the file's path.

Pickles (:func:`load_pickle`) are read by :class:`RestrictedUnpickler`, which can build only lists,
tuples, numbers, numeric numpy arrays and numpy scalars, and is bounded by :data:`LIMITS`:

- the file is read only up to ``file_bytes``; a ``.gzpickle`` is decompressed only up to
  ``data_bytes`` (a gzip bomb is refused after at most that many bytes, never decompressed whole);
- the unpickler runs at most ``ops`` opcodes (each opcode makes at most one object, so this bounds
  the memory the load can take before any check of the value);
- the value is then walked once per distinct object (shared references are followed once, cycles are
  refused) counting ``objects`` (distinct lists, tuples, arrays and numbers), ``depth`` (nesting) and
  ``values`` -- the size of the value with every shared reference unfolded, arrays counted by their
  elements, which is what ``np.asarray(value)`` or any tree walk of the caller would visit. A few
  hundred bytes of lists sharing references (``a = [a, a]`` forty times) unfold to 2^40 values and are
  refused in microseconds instead of hanging whoever walks them.

The limits were set from the author's files (all 205 pickles of the shared author-data folder: the
IJCNN2016, ICONIP2016 and IJCNN2017 folders, training spikes and test runs included): largest file
1,583,218 bytes (``IJCNN2016/triangle/tests/baxter_xyz_dtw_parallel.pickle``), largest pickle
decompressed 1,799,663 bytes (a ``training-spikes/*.gzpickle``, 51 KB compressed), at most 27,025 opcodes
and 3,001 distinct objects (the training spikes; 42,742 and 18,575 in ``IJCNN2017/output_L_L_RDC2.pickle``,
a dict, which is refused as dicts always were), at most 118,792 unfolded values (a training-spikes
file: 1000 steps of (time, spiking indices)) and nesting depth at most 3. Each limit leaves a margin of about ten or
more (:data:`LIMITS`).

``.npy`` arrays are read by :func:`read_npy` (no pickles; the header's dtype and shape are checked
against the expected ones and the file's size before any data is read), which the SpiNNaker description
loader uses too.
"""

from __future__ import annotations

import gzip
import io
import math
import os
import pickle
import re
import stat
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

try:  # numpy >= 2
    from numpy._core.multiarray import _reconstruct as _np_reconstruct, scalar as _np_scalar
except ImportError:  # numpy 1.26
    from numpy.core.multiarray import _reconstruct as _np_reconstruct, scalar as _np_scalar

JOINTS = ("s0", "s1", "e1", "w1")
ENV_VAR = "LSMARM_AUTHOR_DATA"


class AuthorDataError(pickle.UnpicklingError, ValueError):
    """An author file that is refused; the message starts with the file's path and says why."""


class _Refused(Exception):
    """A refusal inside the unpickler; :meth:`RestrictedUnpickler.load` adds the file's name."""


@dataclass(frozen=True)
class PickleLimits:
    """Bounds of :func:`load_pickle` (see the module docstring for the author files' sizes).

    file_bytes: bytes read from the file (compressed size of a ``.gzpickle``); data_bytes: bytes of
    the pickle itself (after decompression); ops: opcodes run; objects: distinct objects in the value;
    values: objects with shared references unfolded, arrays counted by their elements; depth: nesting
    (a number or array alone is 1, a list of arrays 2)."""

    file_bytes: int = 16 << 20
    data_bytes: int = 16 << 20
    ops: int = 500_000
    objects: int = 200_000
    values: int = 1 << 24
    depth: int = 32


LIMITS = PickleLimits()
"""Default limits: 16 MiB file, 16 MiB pickle, 500,000 opcodes, 200,000 objects, 2^24 unfolded values,
depth 32 (against the author files' largest 1.6 MB, 1.8 MB, 42,742, 18,575, 118,792 and 5)."""

_INT_RANGE = (-(2 ** 63), 2 ** 64)  # what a numpy integer array can hold (int64 / uint64)
_MAX_NDIM = 32
_SIMPLE_TYPECODE = re.compile(r"[biuf][1248]")  # numpy's own pickle of a numeric dtype: dtype('f8', 0, 1)


def _short(x, n: int = 80) -> str:
    """A bounded description of a value for an error message (never a huge or recursive repr)."""
    if isinstance(x, (str, bytes)):
        r = repr(x[: n + 1])
        return r if len(x) <= n else r[:n] + "..."
    if isinstance(x, (bool, int, float, type(None))):
        r = repr(x) if not isinstance(x, int) or abs(x) < 10 ** 30 else f"an integer of {x.bit_length()} bits"
        return r[:n]
    if isinstance(x, (list, tuple, dict)):
        return f"a {type(x).__name__} of {len(x)} items"
    return f"a {type(x).__name__}"


# --------------------------------------------------------------------------------------------------
# the unpickler


class _Global:
    """What :meth:`RestrictedUnpickler.find_class` returns: a checked stand-in for an allowed global.

    It has no ``__dict__`` and refuses attributes, so a pickle's BUILD cannot change it."""

    __slots__ = ()

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is read-only")


class _NDArrayClass(_Global):
    """``numpy.ndarray`` as an argument of ``_reconstruct`` only (calling it would allocate any shape)."""


class _Reconstruct(_Global):
    """``numpy.core.multiarray._reconstruct(ndarray, shape, typecode)``: numpy pickles an array as an
    empty ``_reconstruct(ndarray, (0,), b'b')`` filled by BUILD; only empty arrays are made here."""

    def __call__(self, subtype, shape, typecode):
        if subtype is not _NDARRAY:
            raise _Refused(f"_reconstruct of {_short(subtype)}: only numpy.ndarray is accepted")
        if not (isinstance(shape, tuple) and 0 < len(shape) <= _MAX_NDIM
                and all(type(s) is int and s >= 0 for s in shape) and math.prod(shape) == 0):
            raise _Refused(f"_reconstruct with shape {_short(shape)}: numpy pickles an empty array "
                           "here, e.g. (0,)")
        if not (isinstance(typecode, (bytes, str)) and typecode in (b"b", "b")):
            raise _Refused(f"_reconstruct with type code {_short(typecode)}: numpy pickles b'b'")
        return _np_reconstruct(np.ndarray, shape, typecode)


class _DType(_Global):
    """``numpy.dtype(code, align, copy)`` for a numeric code only (``'f8'``, ``'i4'``, ``'b1'``, ...).

    Always a fresh copy: BUILD then sets its byte order, and must never reach numpy's shared dtypes."""

    def __call__(self, code, align=False, copy=True):
        if not (isinstance(code, str) and _SIMPLE_TYPECODE.fullmatch(code)):
            raise _Refused(f"dtype {_short(code)} is not accepted: only numeric dtypes "
                           "(b1, i1..i8, u1..u8, f2..f8)")
        try:
            return np.dtype(code, False, True)
        except (TypeError, ValueError):  # e.g. 'f1', 'b8': not a numpy type
            raise _Refused(f"dtype {_short(code)} is not a numpy type") from None


class _Scalar(_Global):
    """``numpy.core.multiarray.scalar(dtype, data)``: a numeric numpy scalar from its bytes."""

    def __call__(self, dtype, data=None):
        if not (isinstance(dtype, np.dtype) and dtype.kind in "biuf" and dtype.fields is None):
            raise _Refused(f"numpy scalar of {_short(dtype)}: only numeric dtypes are accepted")
        if not (isinstance(data, (bytes, str)) and len(data) == dtype.itemsize):
            raise _Refused(f"numpy scalar {dtype}: data must be {dtype.itemsize} bytes, got "
                                         f"{_short(data)}")
        return _np_scalar(dtype, data.encode("latin1") if isinstance(data, str) else data)


class _Encode(_Global):
    """``_codecs.encode(text, 'latin1')``: how Python 3 protocol-2 pickles store raw bytes."""

    def __call__(self, text, encoding="utf-8"):
        if not (isinstance(text, str) and isinstance(encoding, str) and encoding in ("latin1", "latin-1")):
            raise _Refused(f"_codecs.encode({_short(text)}, {_short(encoding)}): only latin1 "
                           "text is accepted")
        return text.encode("latin1")


class _EmptyBytes(_Global):
    """``bytes()``: how Python 3 pickles empty bytes (an empty array's data) below protocol 3."""

    def __call__(self, *args):
        if args:
            raise _Refused(f"bytes{_short(args)}: only bytes() (empty) is accepted")
        return b""


_NDARRAY = _NDArrayClass()
_RECONSTRUCT, _SCALAR = _Reconstruct(), _Scalar()
_ALLOWED_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"): _RECONSTRUCT, ("numpy._core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy.core.multiarray", "scalar"): _SCALAR, ("numpy._core.multiarray", "scalar"): _SCALAR,
    ("numpy", "ndarray"): _NDARRAY, ("numpy", "dtype"): _DType(),
    ("_codecs", "encode"): _Encode(), ("builtins", "bytes"): _EmptyBytes(), ("__builtin__", "bytes"): _EmptyBytes(),
}

# opcodes that build only lists, tuples, numbers, strings/bytes (arguments of the globals above), the
# memo and the globals; dict/set/frozenset, persistent ids, extensions, INST/OBJ/NEWOBJ and
# out-of-band buffers are not among them
_OPCODES = (
    pickle.MARK, pickle.STOP, pickle.POP, pickle.POP_MARK, pickle.DUP, pickle.FLOAT, pickle.INT, pickle.BININT,
    pickle.BININT1, pickle.LONG, pickle.BININT2, pickle.NONE, pickle.REDUCE, pickle.STRING, pickle.BINSTRING,
    pickle.SHORT_BINSTRING, pickle.UNICODE, pickle.BINUNICODE, pickle.APPEND, pickle.BUILD, pickle.GLOBAL,
    pickle.APPENDS, pickle.GET, pickle.BINGET, pickle.LONG_BINGET, pickle.LIST, pickle.EMPTY_LIST, pickle.PUT,
    pickle.BINPUT, pickle.LONG_BINPUT, pickle.TUPLE, pickle.EMPTY_TUPLE, pickle.BINFLOAT,  # protocols 0-1
    pickle.PROTO, pickle.TUPLE1, pickle.TUPLE2, pickle.TUPLE3, pickle.NEWTRUE, pickle.NEWFALSE, pickle.LONG1,
    pickle.LONG4,  # protocol 2
    pickle.BINBYTES, pickle.SHORT_BINBYTES,  # protocol 3
    pickle.SHORT_BINUNICODE, pickle.BINUNICODE8, pickle.BINBYTES8, pickle.STACK_GLOBAL, pickle.MEMOIZE,
    pickle.FRAME,  # protocol 4
)


def _build_array(inst: np.ndarray, state) -> None:
    """BUILD of an array: ``(version, shape, dtype, fortran, data)`` with data exactly shape x itemsize bytes."""
    st = state[1:] if isinstance(state, tuple) and len(state) == 5 and type(state[0]) is int and state[0] == 1 \
        else state
    if not (isinstance(st, tuple) and len(st) == 4):
        raise _Refused(f"array state {_short(state)} is not numpy's (version, shape, dtype, order, data)")
    shape, dtype, fortran, data = st
    if not (isinstance(shape, tuple) and len(shape) <= _MAX_NDIM and all(type(s) is int and s >= 0 for s in shape)):
        raise _Refused(f"array shape {_short(shape)} is not a tuple of at most {_MAX_NDIM} sizes >= 0")
    if not (isinstance(dtype, np.dtype) and dtype.kind in "biuf" and dtype.fields is None and not dtype.hasobject):
        raise _Refused(f"array of dtype {_short(dtype)} is not numeric")
    if type(fortran) not in (bool, int) or fortran not in (0, 1):
        raise _Refused(f"array order flag {_short(fortran)} is not a boolean")
    nbytes = math.prod(shape) * dtype.itemsize
    if not isinstance(data, (bytes, str)) or len(data) != nbytes:
        raise _Refused(f"array {shape} of {dtype}: data must be {nbytes} bytes, got {_short(data)}")
    inst.__setstate__(state)


def _build_dtype(inst: np.dtype, state) -> None:
    """BUILD of a dtype: only numpy's state of a plain numeric dtype, ``(3, byte order, None, None, None,
    -1, -1, 0)`` (other states can set numpy's internal flags, e.g. mark a float dtype as holding objects)."""
    if not (isinstance(state, tuple) and len(state) == 8 and all(type(v) is int for v in state[:1] + state[5:])
            and state[0] == 3 and state[5:] == (-1, -1, 0) and isinstance(state[1], str)
            and state[1] in ("<", ">", "|", "=") and state[2:5] == (None, None, None)):
        raise _Refused(f"dtype state {_short(state)} is not that of a plain numeric dtype (numpy's "
                       "(3, byte order, None, None, None, -1, -1, 0))")
    inst.__setstate__(state)


class RestrictedUnpickler(pickle._Unpickler):
    """An unpickler that can build only numpy arrays/scalars and plain containers and numbers.

    It is the pure-Python unpickler (``pickle._Unpickler``) with a reduced opcode table: every opcode is
    counted (at most ``limits.ops``), REDUCE calls only the checked stand-ins of the allowed globals,
    BUILD fills only arrays and dtypes from numpy's own states, and ``find_class`` imports nothing.
    :meth:`load` raises only :class:`AuthorDataError` naming ``where`` (refused content, or a truncated or
    damaged stream). The value still has to be checked (:func:`load_pickle` does)."""

    dispatch: dict = {}

    def __init__(self, file, *, encoding: str = "latin1", where: str = "pickle", limits: PickleLimits = LIMITS):
        super().__init__(file, encoding=encoding)
        self.where = where
        self.limits = limits
        self.ops = 0

    def find_class(self, module: str, name: str):
        obj = _ALLOWED_GLOBALS.get((module, name))
        if obj is None:
            raise _Refused(f"refusing to load {str(module)[:60]}.{str(name)[:60]}: only numpy arrays, lists and "
                           "numbers are accepted")
        return obj

    def _reduce(self):
        args = self.stack.pop()
        func = self.stack[-1]
        if not isinstance(func, _Global) or func is _NDARRAY:
            what = "numpy.ndarray itself (it would allocate any shape)" if func is _NDARRAY else _short(func)
            raise _Refused(f"a pickle may call only numpy's array, dtype and scalar constructors, not {what}")
        if not isinstance(args, tuple):
            raise _Refused(f"REDUCE arguments are {_short(args)}, not a tuple")
        self.stack[-1] = func(*args)

    def _build(self):
        state = self.stack.pop()
        inst = self.stack[-1]
        if type(inst) is np.ndarray:
            _build_array(inst, state)
        elif isinstance(inst, np.dtype):
            _build_dtype(inst, state)
        else:
            raise _Refused(f"BUILD of {_short(inst)}: only numpy arrays and dtypes are built")

    def _unknown(self, code: int):
        raise _Refused(f"pickle opcode {bytes([code])!r} is not accepted (only lists, tuples, numbers and numpy "
                       "arrays)")

    def load(self):
        """The unpickled value; any refusal or damage is an :class:`AuthorDataError` naming ``where``."""
        try:
            return super().load()
        except _Refused as e:
            raise AuthorDataError(f"{self.where}: {e}") from None
        except MemoryError:  # a limit that failed to bound the load: not the file's damage
            raise
        except Exception as e:  # truncated or damaged streams: EOFError, UnpicklingError, ValueError, KeyError, ...
            raise AuthorDataError(f"{self.where}: not a readable pickle ({type(e).__name__}: {str(e)[:200]}); the "
                                  "file is corrupted or truncated") from None


def _counted(fn):
    def op(self):
        self.ops += 1
        if self.ops > self.limits.ops:
            raise _Refused(f"the pickle runs more than {self.limits.ops} opcodes (PickleLimits.ops)")
        fn(self)
    return op


class _Dispatch(dict):
    def __missing__(self, code):
        return lambda self, code=code: self._unknown(code)


RestrictedUnpickler.dispatch = _Dispatch({
    op[0]: _counted({pickle.REDUCE: RestrictedUnpickler._reduce, pickle.BUILD: RestrictedUnpickler._build}.get(
        op, pickle._Unpickler.dispatch[op[0]])) for op in _OPCODES})


# --------------------------------------------------------------------------------------------------
# the value


_END = object()


def _leaf(x, where: str) -> int:
    """Unfolded size of a non-container value (array: its elements); refuses anything not numeric."""
    if isinstance(x, np.ndarray):
        if type(x) is not np.ndarray or x.dtype.kind not in "biuf" or x.dtype.fields is not None:
            raise AuthorDataError(f"{where}: array of dtype {x.dtype} is not numeric")
        return max(1, x.size)
    if isinstance(x, int):
        if not _INT_RANGE[0] <= x < _INT_RANGE[1]:
            raise AuthorDataError(f"{where}: the integer {_short(x)} does not fit in 64 bits")
        return 1
    if isinstance(x, (float, np.number)):
        return 1
    raise AuthorDataError(f"{where}: {type(x).__name__} is not an array, list or number")


def _check_value(x, where: str, limits: PickleLimits = LIMITS) -> None:
    """Check a loaded value: only lists/tuples of arrays and numbers, within ``limits``' objects, values
    and depth, no cycles. Each distinct object is visited once (iterative post-order walk with a memo of
    every container's (height, unfolded size)), so shared references cost nothing and nothing recurses."""

    def refuse(what: str):
        raise AuthorDataError(f"{where}: the value {what}")

    too_deep = f"nests deeper than {limits.depth} levels (PickleLimits.depth)"
    too_many = f"has more than {limits.objects} objects (PickleLimits.objects)"
    too_big = (f"unfolds to more than {limits.values} elements (arrays by their elements, shared references "
               "each time they appear; PickleLimits.values)")
    if not isinstance(x, (list, tuple)):
        if _leaf(x, where) > limits.values:
            refuse(too_big)
        return
    done: dict[int, tuple[int, int]] = {}  # id -> (height, unfolded size) of finished containers
    leaves: set[int] = set()
    on_path: set[int] = {id(x)}
    stack = [(x, iter(x), [1, 1])]  # container, its children, [height, unfolded size] so far

    def add(acc, h, v):  # a child of height h and unfolded size v, under the container at depth len(stack)
        acc[0] = max(acc[0], h + 1)
        acc[1] += v
        if acc[1] > limits.values:
            refuse(too_big)
        if len(stack) + h > limits.depth:
            refuse(too_deep)

    while stack:
        obj, children, acc = stack[-1]
        child = next(children, _END)
        if child is _END:
            stack.pop()
            on_path.discard(id(obj))
            done[id(obj)] = (acc[0], acc[1])
            if stack:
                add(stack[-1][2], acc[0], acc[1])
            continue
        cid = id(child)
        if isinstance(child, (list, tuple)):
            if cid in on_path:
                refuse("contains itself (a reference cycle)")
            if cid in done:
                add(acc, *done[cid])
                continue
            if len(stack) + 1 > limits.depth:
                refuse(too_deep)
            if len(done) + len(stack) + len(leaves) >= limits.objects:
                refuse(too_many)
            on_path.add(cid)
            stack.append((child, iter(child), [1, 1]))
        else:
            v = _leaf(child, where)
            if cid not in leaves:
                leaves.add(cid)
                if len(done) + len(stack) + len(leaves) > limits.objects:
                    refuse(too_many)
            add(acc, 1, v)


def _read_bounded(path: Path, limit: int) -> bytes:
    """The bytes of the regular file ``path``, refusing one longer than ``limit`` bytes."""
    with open(path, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise AuthorDataError(f"{path}: not a regular file")
        if st.st_size > limit:
            raise AuthorDataError(f"{path}: the file has {st.st_size} bytes, more than {limit} "
                                  "(PickleLimits.file_bytes)")
        raw = f.read(st.st_size + 1)
    if len(raw) > limit:  # grew while being read
        raise AuthorDataError(f"{path}: the file has more than {limit} bytes (PickleLimits.file_bytes)")
    return raw


def _gunzip(raw: bytes, limit: int, where: str) -> bytes:
    """Decompress in 64 KiB pieces, stopping as soon as more than ``limit`` bytes came out."""
    parts, n = [], 0
    try:
        with gzip.GzipFile(fileobj=io.BytesIO(raw)) as g:
            while n <= limit:
                part = g.read(1 << 16)
                if not part:
                    break
                parts.append(part)
                n += len(part)
    except (OSError, EOFError, zlib.error) as e:
        raise AuthorDataError(f"{where}: not a readable gzip file ({type(e).__name__}: {str(e)[:200]}); the file is "
                              "corrupted or truncated") from None
    if n > limit:
        raise AuthorDataError(f"{where}: decompresses to more than {limit} bytes (PickleLimits.data_bytes); refused "
                              "before decompressing further")
    return b"".join(parts)


def load_pickle(path: str | Path, limits: PickleLimits = LIMITS):
    """Load one of the author's pickles (gzip if it ends in .gzpickle) with the restricted unpickler.

    Raises :class:`AuthorDataError` naming the file for anything refused, damaged or over ``limits``
    (``OSError`` as ``open`` raises it when the file cannot be read)."""
    path = Path(path)
    where = str(path)
    raw = _read_bounded(path, limits.file_bytes)
    data = _gunzip(raw, limits.data_bytes, where) if path.suffix == ".gzpickle" else raw
    if len(data) > limits.data_bytes:
        raise AuthorDataError(f"{where}: the pickle is larger than {limits.data_bytes} bytes (PickleLimits.data_bytes)")
    value = RestrictedUnpickler(io.BytesIO(data), where=where, limits=limits).load()
    _check_value(value, where, limits)
    return value


# --------------------------------------------------------------------------------------------------
# .npy arrays


def read_npy(path: str | Path, *, max_bytes: int, dtype=None, shape=None, error=AuthorDataError) -> np.ndarray:
    """Read a ``.npy`` file without pickles, checking its header before reading any data.

    The header (format 1.0 or 2.0, read by ``np.lib.format.read_magic`` / ``read_array_header_*``) must
    declare a plain numeric dtype (and ``dtype`` if given), a shape (equal to ``shape`` if given, where a
    ``None`` entry matches any size) whose data is at most ``max_bytes``, and exactly that many bytes must
    follow it. The array is then read into memory as ``np.load`` returns it (writable, C or Fortran
    order as stored). Raises ``error`` (default :class:`AuthorDataError`) naming the file."""
    path = Path(path)
    try:
        f = open(path, "rb")
    except OSError as e:
        raise error(f"{path}: cannot be opened ({type(e).__name__}: {e.strerror})") from None
    with f:
        try:
            size = os.fstat(f.fileno()).st_size
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                hshape, fortran, hdtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                hshape, fortran, hdtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f"format version {version} is not 1.0 or 2.0")
        except MemoryError:
            raise
        except Exception as e:  # numpy raises ValueError for bad magic / headers, OSError/EOFError when short
            raise error(f"{path}: not a readable .npy file ({type(e).__name__}: {str(e)[:200]}); the file is "
                        "corrupted or truncated") from None
        if hdtype.hasobject or hdtype.kind not in "biuf" or hdtype.fields is not None or hdtype.subdtype is not None:
            raise error(f"{path}: dtype {hdtype} is not a plain numeric dtype")
        if dtype is not None and hdtype != np.dtype(dtype):
            raise error(f"{path}: dtype {hdtype.str}, expected {np.dtype(dtype).str}")
        if not all(type(s) is int and s >= 0 for s in hshape):
            raise error(f"{path}: the header's shape {_short(hshape)} is not a tuple of sizes >= 0")
        if len(hshape) > _MAX_NDIM:
            raise error(f"{path}: {len(hshape)} dimensions; at most {_MAX_NDIM} are accepted")
        if shape is not None and (len(hshape) != len(shape) or any(
                w is not None and w != h for w, h in zip(shape, hshape))):
            want = tuple("any" if w is None else w for w in shape)
            raise error(f"{path}: shape {hshape}, expected {want}")
        nbytes = math.prod(hshape) * hdtype.itemsize
        if nbytes > max_bytes:
            raise error(f"{path}: the header declares {hshape} {hdtype} ({nbytes} bytes); at most {max_bytes} "
                        "bytes are accepted")
        have = size - f.tell()
        if have != nbytes:
            raise error(f"{path}: {have} data bytes follow the header, the declared {hshape} {hdtype} needs "
                        f"{nbytes} (truncated or corrupted)")
        flat = np.empty(math.prod(hshape), dtype=hdtype)
        try:
            got = f.readinto(flat.view(np.uint8))
        except OSError as e:
            raise error(f"{path}: cannot be read ({type(e).__name__}: {e})") from None
        if got != nbytes:
            raise error(f"{path}: only {got} of {nbytes} data bytes could be read (truncated)")
    if fortran:
        return flat.reshape(hshape[::-1]).transpose()
    return flat.reshape(hshape)


# --------------------------------------------------------------------------------------------------
# the author's folders


def data_root(path: str | Path | None = None) -> Path:
    """The author-data folder from ``path`` or ``$LSMARM_AUTHOR_DATA``; raises if neither exists."""
    p = path or os.environ.get(ENV_VAR)
    if not p:
        raise FileNotFoundError(f"no author data folder: pass --author-data PATH or set {ENV_VAR}")
    p = Path(p)
    if not (p / "IJCNN2016").is_dir():
        raise FileNotFoundError(f"{p} is not the author-data folder (no IJCNN2016/ inside)")
    return p


@dataclass
class ShapeArtifacts:
    """One chapter-5 shape: tip path (n, 2) m, V-REP teacher joints (n, 4) rad, start joints (4,),
    bias and range (4,), liquid seeds (5 x [R0..R4, input noise]), readouts per liquid as
    (coef (4, 600), intercept (4,))."""

    shape: str
    path: np.ndarray
    joints: np.ndarray
    start: np.ndarray
    bias: np.ndarray
    range_: np.ndarray
    seeds: list
    readouts: list


_NPY_BYTES = LIMITS.file_bytes


def _asarray(value, path: Path, what: str, dtype=None) -> np.ndarray:
    try:
        return np.asarray(value, dtype=dtype)
    except (ValueError, TypeError, OverflowError):
        raise AuthorDataError(f"{path}: {what} is not a numeric array ({_short(value)})") from None


def _float_array(value, path: Path, shape: tuple, what: str) -> np.ndarray:
    """``value`` as float64 of ``shape`` (None: any size), or an AuthorDataError naming the file."""
    a = _asarray(value, path, what, np.float64)
    if a.ndim != len(shape) or any(w is not None and w != h for w, h in zip(shape, a.shape)):
        want = tuple("n" if w is None else w for w in shape)
        raise AuthorDataError(f"{path}: {what} has shape {a.shape}, expected {want}")
    return a


def _seeds(path: Path) -> list:
    """The liquids' seeds: a list of [R0, R1, R2, R3, R4, input noise] (6 integers in [0, 2^32) each)."""
    value = load_pickle(path)
    if not isinstance(value, (list, tuple)) or not value:
        raise AuthorDataError(f"{path}: the seeds must be a non-empty list, got {_short(value)}")
    out = []
    for k, s in enumerate(value):
        a = _asarray(s, path, f"liquid {k}'s seeds")
        if a.shape != (6,) or a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= 2 ** 32:
            raise AuthorDataError(f"{path}: liquid {k}'s seeds must be 6 integers in [0, 2^32) "
                                  "([R0..R4, input noise]), got " + (f"shape {a.shape} of {a.dtype}"))
        out.append(a.astype(np.int64).tolist())
    return out


def _readout_rows(paths: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    """(coef (J, N), intercept (J,)) from one [coef (N,), intercept] pickle per joint."""
    coefs, icpts = [], []
    for p in paths:
        r = load_pickle(p)
        if not isinstance(r, (list, tuple)) or len(r) != 2:
            raise AuthorDataError(f"{p}: a readout must be [coef (N,), intercept], got {_short(r)}")
        coefs.append(_float_array(r[0], p, (None,), "the coefficients"))
        icpts.append(float(_float_array(r[1], p, (), "the intercept")))
        if coefs[-1].shape != coefs[0].shape:
            raise AuthorDataError(f"{p}: {coefs[-1].size} coefficients, {paths[0].name} has {coefs[0].size}")
    return np.stack(coefs), np.array(icpts)


def load_shape(shape: str, root: str | Path | None = None) -> ShapeArtifacts:
    """Read the author's IJCNN2016 (chapter 5) files of ``shape``."""
    from .tasks import SHAPES

    if shape not in SHAPES:
        raise ValueError(f"shape={shape!r} is not allowed; choose one of {SHAPES}")
    d = data_root(root) / "IJCNN2016" / shape
    seeds = _seeds(d / "liqseeds.gzpickle")
    readouts = [_readout_rows([d / f"coefficients_residues_{j}_linear{k}.pickle" for j in JOINTS])
                for k in range(len(seeds))]
    path = d / f"{shape}.pickle"
    return ShapeArtifacts(
        shape=shape, path=_float_array(load_pickle(path), path, (None, 2), "the tip path"),
        joints=read_npy(d / f"XY_movement_{shape}.npy", max_bytes=_NPY_BYTES, shape=(None, 4)).astype(np.float64),
        start=read_npy(d / "starting_joint_pos.npy", max_bytes=_NPY_BYTES, shape=(4,)).astype(np.float64),
        bias=_float_array(load_pickle(d / "bias_0.pickle"), d / "bias_0.pickle", (4,), "the bias"),
        range_=_float_array(load_pickle(d / "ranges_0.pickle"), d / "ranges_0.pickle", (4,), "the range"),
        seeds=seeds, readouts=readouts)


def load_iconip(root: str | Path | None = None) -> dict:
    """Read the author's ICONIP2016 (chapter 6) square readouts: {'modular': [(coef (4, 600),
    intercept (4,))] * 5, 'monolithic': (coef (4, 3000), intercept (4,)), 'seeds', 'joints'}."""
    d = data_root(root) / "ICONIP2016" / "square"
    modular = [_readout_rows([d / f"coefficients_residues_{j}_linear{k}_Modular.pickle" for j in JOINTS])
               for k in range(5)]
    mono = _readout_rows([d / f"coefficients_residues_{j}_linear_Monolithic.pickle" for j in JOINTS])
    return {"modular": modular, "monolithic": mono, "seeds": _seeds(d / "liqseeds.gzpickle"),
            "joints": read_npy(d / "XY_movement_square.npy", max_bytes=_NPY_BYTES, shape=(None, 4)).astype(np.float64)}
