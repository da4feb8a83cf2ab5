"""A compiled-C fast path for calling a policy from Python.

The policy's SX Function is generated as C (CasADi's code generator), wrapped
in two small entry points (one state; a loop over many states) and built into
a shared library with the system C compiler, cached by the source's hash.
Python calls it through ctypes with preallocated buffers, which costs a few
microseconds per call instead of the ~25 us of CasADi's virtual machine.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

WRAPPER = """
/* treespec entry points for {fname} */
#define TS_SZ_ARG {sz_arg}
#define TS_SZ_RES {sz_res}
#define TS_SZ_IW {sz_iw}
#define TS_SZ_W {sz_w}

int {fname}_one(const casadi_real *q, const casadi_real *p, casadi_real *out) {{
  const casadi_real *arg[TS_SZ_ARG + 1];
  casadi_real *res[TS_SZ_RES + 1];
  casadi_int iw[TS_SZ_IW + 1];
  casadi_real w[TS_SZ_W + 1];
  arg[0] = q; arg[1] = p; res[0] = out;
  return {fname}(arg, res, iw, w, 0);
}}

int {fname}_many(const casadi_real *Q, const casadi_real *P, long long p_stride,
                 casadi_real *OUT, long long n) {{
  const casadi_real *arg[TS_SZ_ARG + 1];
  casadi_real *res[TS_SZ_RES + 1];
  casadi_int iw[TS_SZ_IW + 1];
  casadi_real w[TS_SZ_W + 1];
  long long k;
  for (k = 0; k < n; ++k) {{
    arg[0] = Q + k * {nq}; arg[1] = P + k * p_stride; res[0] = OUT + k * {nout};
    if ({fname}(arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}
"""


def cache_dir() -> Path:
    root = os.environ.get("TREESPEC_CACHE") or Path.home() / ".cache" / "treespec"
    return Path(root)


def find_compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def generate_source(f: ca.Function, extra_source: str = "") -> str:
    """C source of ``f`` plus the ``<name>_one`` / ``<name>_many`` entry points.

    ``extra_source`` defines external functions that ``f`` calls (learned leaves).
    """
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False, "casadi_real": "double",
                                                "casadi_int": "long long"})
        cg.add(f)
        path = cg.generate(tmp + os.sep)
        src = Path(path).read_text()
    return src + extra_source + WRAPPER.format(fname=f.name(), sz_arg=f.sz_arg(), sz_res=f.sz_res(),
                                sz_iw=f.sz_iw(), sz_w=f.sz_w(), nq=f.size1_in(0),
                                nout=f.numel_out(0))


def build_library(f: ca.Function, flags: tuple[str, ...] = ("-O2",),
                  extra_source: str = "") -> Path | None:
    """Build (or reuse from the cache) the shared library of ``f``; None without a compiler."""
    cc = find_compiler()
    if cc is None:
        return None
    src = generate_source(f, extra_source)
    key = hashlib.sha256((src + " ".join(flags)).encode()).hexdigest()[:20]
    lib = cache_dir() / f"{f.name()}-{key}.so"
    if lib.exists():
        return lib
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        c_file = Path(tmp) / f"{f.name()}.c"
        c_file.write_text(src)
        out = Path(tmp) / lib.name
        proc = subprocess.run([cc, *flags, "-shared", "-fPIC", "-o", str(out), str(c_file), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            return None
        os.replace(out, lib)  # atomic: parallel builders never see half a file
    return lib


class NativeFunction:
    """ctypes binding of ``<name>_one`` and ``<name>_many`` with reusable buffers."""

    def __init__(self, lib_path: Path, name: str, n_in: int, n_par: int, n_out: int):
        self._lib = ctypes.CDLL(str(lib_path))
        ptr = ctypes.c_void_p
        self._one = getattr(self._lib, f"{name}_one")
        self._one.argtypes = [ptr, ptr, ptr]
        self._one.restype = ctypes.c_int
        self._many = getattr(self._lib, f"{name}_many")
        self._many.argtypes = [ptr, ptr, ctypes.c_longlong, ptr, ctypes.c_longlong]
        self._many.restype = ctypes.c_int
        self.n_in, self.n_par, self.n_out = n_in, n_par, n_out
        self._q = np.zeros(n_in)
        self._p = np.zeros(max(n_par, 1))
        self._out = np.zeros(n_out)
        self._ptrs = (self._q.ctypes.data, self._p.ctypes.data, self._out.ctypes.data)

    def set_params(self, p: np.ndarray) -> None:
        """Fill the parameter buffer that ``one`` reads."""
        self._p[:self.n_par] = p

    def one(self, q: np.ndarray) -> np.ndarray:
        """qd for q, with the parameters last given to ``set_params``."""
        self._q[:] = q
        self._one(*self._ptrs)
        return self._out.copy()

    def many(self, Q: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Q (N, n_in); P (n_par,) shared or (N, n_par) per state -> (N, n_out)."""
        Q = np.ascontiguousarray(Q, dtype=float)
        n = Q.shape[0]
        P = np.ascontiguousarray(P, dtype=float)
        stride = self.n_par if P.ndim == 2 else 0
        if P.size == 0:
            P = np.zeros(1)
        out = np.empty((n, self.n_out))
        self._many(Q.ctypes.data, P.ctypes.data, stride, out.ctypes.data, n)
        return out
