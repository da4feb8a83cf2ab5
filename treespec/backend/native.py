"""A compiled-C fast path for calling a policy from Python, and the one C build helper.

The deployed policy's C (the text the export writes, :func:`treespec.backend.codegen.deployed_c`),
wrapped in two small entry points (one state; a loop over many states), is built into
a shared library with the system C compiler, cached by the source's hash (and
the CPU, for ``-march=native``). Python calls it through ctypes, which costs a
few microseconds per call instead of the ~25 us of CasADi's virtual machine.

Every build goes through :func:`compile_shared`, which reports each failure
(no compiler, a failing one, an unwritable cache) as a :class:`NativeBuildError`
that names the cause and the fix. The entry points check their inputs and
outputs for NaN and infinity (status 1 and 2, as in the exported C) and refuse
to be built with ``-ffast-math``, which would remove those checks.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shlex
import shutil
import stat
import subprocess
import tempfile
import threading
from functools import cache
from pathlib import Path

import numpy as np

from ..errors import NativeBuildError

# Every generated file starts with this: fast math folds the finiteness checks away
# (x - x == 0 becomes true), so a policy would return NaN with status 0.
FAST_MATH_GUARD = """
#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "treespec checks for NaN and infinity: build without -ffast-math or -ffinite-math-only"
#endif
"""

# The deployed C's potential sits inside #ifndef of this macro (codegen.deployed_c): the
# fast path, which calls only the policy, builds the text with it defined.
POLICY_ONLY = "TREESPEC_POLICY_ONLY"

WRAPPER = """
/* treespec entry points for {fname}: 0 ok, 1 input not finite, 2 result not finite */
#define TS_SZ_ARG {sz_arg}
#define TS_SZ_RES {sz_res}
#define TS_SZ_IW {sz_iw}
#define TS_SZ_W {sz_w}

static int {fname}_finite(const casadi_real *x, long long n) {{
  long long i;
  casadi_real acc = 0.0;
  for (i = 0; i < n; ++i) acc += x[i] - x[i]; /* 0 for finite x, NaN for NaN and inf */
  return acc == 0.0;
}}

int {fname}_one(const casadi_real *q, const casadi_real *p, casadi_real *out) {{
  const casadi_real *arg[TS_SZ_ARG + 1];
  casadi_real *res[TS_SZ_RES + 1];
  casadi_int iw[TS_SZ_IW + 1];
  casadi_real w[TS_SZ_W + 1];
  if (!{fname}_finite(q, {nq}) || !{fname}_finite(p, {npar})) return 1;
  arg[0] = q; arg[1] = p; res[0] = out;
  if ({fname}(arg, res, iw, w, 0) || !{fname}_finite(out, {nout})) return 2;
  return 0;
}}

/* each state's status in status[k], its output zeroed when not 0; the number that failed.
 * The loop repeats _one's checks inline (workspace declared once, the shared parameters
 * checked once); a first version that called _one per state, with branchy checks, measured
 * 1.09x the unchecked batch (docs/performance.md). */
long long {fname}_many(const casadi_real *Q, const casadi_real *P, long long p_stride,
                       casadi_real *OUT, long long n, int *status) {{
  const casadi_real *arg[TS_SZ_ARG + 1];
  casadi_real *res[TS_SZ_RES + 1];
  casadi_int iw[TS_SZ_IW + 1];
  casadi_real w[TS_SZ_W + 1];
  long long k, failed = 0, i;
  int shared_ok = p_stride != 0 || {fname}_finite(P, {npar});
  for (k = 0; k < n; ++k) {{
    const casadi_real *q = Q + k * {nq}, *p = P + k * p_stride;
    casadi_real *out = OUT + k * {nout};
    int rc = 0;
    if (!shared_ok || !{fname}_finite(q, {nq}) || (p_stride && !{fname}_finite(p, {npar}))) {{
      rc = 1;
    }} else {{
      arg[0] = q; arg[1] = p; res[0] = out;
      if ({fname}(arg, res, iw, w, 0) || !{fname}_finite(out, {nout})) rc = 2;
    }}
    status[k] = rc;
    if (rc) {{
      for (i = 0; i < {nout}; ++i) out[i] = 0.0;
      ++failed;
    }}
  }}
  return failed;
}}
"""


def cache_dir() -> Path:
    root = os.environ.get("TREESPEC_CACHE") or Path.home() / ".cache" / "treespec"
    return Path(root)


def compiler_command() -> list[str] | None:
    """The C compiler as a command: ``$CC`` split like a shell (``ccache gcc``), else cc/gcc."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        return shlex.split(cc)
    found = shutil.which("cc") or shutil.which("gcc")
    return [found] if found else None


def find_compiler() -> str | None:
    """The compiler command as one string, for messages; None when there is none."""
    cmd = compiler_command()
    return shlex.join(cmd) if cmd else None


@cache
def _quick_o2(cmd: tuple[str, ...]) -> tuple[str, ...]:
    """GCC's flags that shorten an -O2 build of straight-line code at no measurable cost
    per call: without the second instruction-scheduling pass the Panda example's policy
    built in about 0.9x the time, its calls the same (docs/performance.md#bench-compile).
    Only for a compiler that is GCC by its file name; others get plain -O2."""
    if not cmd:
        return ()
    name = Path(shutil.which(cmd[-1]) or cmd[-1]).resolve().name
    return ("-fno-schedule-insns2",) if "gcc" in name and "clang" not in name else ()


@cache
def cpu_signature() -> str:
    """What ``-march=native`` code depends on: the CPU's model and feature flags."""
    try:
        info = Path("/proc/cpuinfo").read_text()
        lines = [ln for ln in info.splitlines() if ln.startswith(("model name", "flags"))][:2]
        return hashlib.sha256("\n".join(lines).encode()).hexdigest()[:16]
    except OSError:
        return platform.machine() + platform.processor()


def compile_shared(name: str, source: str, flags: tuple[str, ...]) -> Path:
    """Build ``source`` into ``<cache>/<name>-<key>.so`` (or reuse it); the one C build.

    The key covers the source, the flags, the compiler command and, with
    ``-march=native``, the CPU. Builds run in a folder inside the cache, so the
    final rename never crosses filesystems, and parallel builders never see half
    a file. Raises :class:`NativeBuildError` naming the cause and the fix.
    """
    cmd = compiler_command()
    if cmd is None:
        raise NativeBuildError("no C compiler found: install gcc or clang, or set CC")
    native = any(f.startswith("-march=native") for f in flags)
    key_text = "\n".join([source, " ".join(flags), shlex.join(cmd),
                          cpu_signature() if native else ""])
    key = hashlib.sha256(key_text.encode()).hexdigest()[:20]
    root = cache_dir()
    lib = root / f"{name}-{key}.so"
    if _verified(lib):
        return lib
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=".build-", dir=root)
    except OSError as exc:
        raise NativeBuildError(f"the build cache {root} is not writable ({exc.strerror}): set "
                               "TREESPEC_CACHE to a writable folder") from None
    try:
        c_file = Path(tmp) / f"{name}.c"
        c_file.write_text(source)
        out = Path(tmp) / lib.name
        try:
            proc = subprocess.run([*cmd, *flags, "-shared", "-fPIC", "-o", str(out), str(c_file),
                                   "-lm"], capture_output=True, text=True, timeout=900)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise NativeBuildError(f"the C compiler '{shlex.join(cmd)}' could not be run "
                                   f"({exc}); install one or set CC") from None
        if proc.returncode != 0 or not out.is_file():
            log = " ".join(proc.stderr.strip().splitlines()[:3])[:400]
            raise NativeBuildError(f"'{shlex.join(cmd)}' failed to build {name} (exit "
                                   f"{proc.returncode}){': ' + log if log else ''}; fix or "
                                   "unset CC")
        try:
            record = Path(tmp) / "record"
            record.write_text(_record(out))
            os.replace(out, lib)
            os.replace(record, _record_path(lib))
        except OSError as exc:
            raise NativeBuildError(f"the build cache {root} is not writable ({exc.strerror}): "
                                   "set TREESPEC_CACHE to a writable folder") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return lib


def _record_path(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def _record(lib: Path) -> str:
    """The size and sha256 of a library as built: ``<bytes> <hex digest>``."""
    data = lib.read_bytes()
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}\n"


def _verified(lib: Path) -> bool:
    """Whether ``lib`` is the library this cache built: a regular file of the size and
    sha256 recorded beside it when it was built. A truncated, replaced or unrecorded
    library is built again instead of loaded (loading a damaged one can kill the
    process with SIGBUS or run what was put there)."""
    try:
        st = os.stat(lib, follow_symlinks=False)
        recorded = _record_path(lib).read_text()[:200].split()
        if not stat.S_ISREG(st.st_mode) or len(recorded) != 2 or \
                int(recorded[0]) != st.st_size:
            return False
        return _record(lib).split() == recorded
    except (OSError, ValueError):
        return False


def build_native(fname: str, source: str, sizes: dict[str, int], vector_loops: bool, dof: int,
                 defaults: np.ndarray) -> NativeFunction:
    """The library of a deployed policy's C (``source``, defining ``fname`` (q, params) ->
    qd with CasADi's ABI and workspace ``sizes``), with the ``<fname>_one`` and
    ``<fname>_many`` entry points, built (or reused from the cache) and bound.

    ``vector_loops``: the source holds hand-written loops (learned and collision
    leaves); the learned leaves' are SIMD at any level (with AVX2 clones on x86-64),
    the collision leaves' are left to the auto-vectoriser, and both run fastest built
    for the machine's own vector width, so the library is then built for, and cached
    on, the machine that calls it.
    Raises :class:`NativeBuildError`.
    """
    npar = defaults.size
    text = native_source(fname, source, sizes, dof, npar)
    quick = _quick_o2(tuple(compiler_command() or ()))
    flags = ("-O3", "-march=native") if vector_loops else ("-O2", *quick)
    # products and sums rounded one by one, as the export builds them (-std=c99 turns
    # contraction off; GNU C would fuse a * b + c where the target has FMA, and then a
    # parameter of 1e308 overflows in one build and not in the other): the statuses and
    # results of Python's C path and of the exported C are the same. The learned leaves'
    # kernels fuse in both, by their own pragma (learned_c.CONTRACT_BEGIN).
    flags = (*flags, "-ffp-contract=off")
    lib = compile_shared(fname, text, (*flags, f"-D{POLICY_ONLY}"))  # the potential left out
    return NativeFunction(lib, fname, dof, npar, dof, defaults)


def native_source(fname: str, source: str, sizes: dict[str, int], dof: int, npar: int) -> str:
    """``source`` with the ``<fname>_one`` and ``<fname>_many`` entry points appended: the
    text the fast path builds."""
    return source + WRAPPER.format(fname=fname, sz_arg=sizes["arg"], sz_res=sizes["res"],
                                   sz_iw=sizes["iw"], sz_w=sizes["w"], nq=dof, npar=npar,
                                   nout=dof)


class _Buffers:
    """One thread's q, parameter and output buffers, and their addresses."""

    __slots__ = ("q", "p", "out", "pq", "pp", "pout")

    def __init__(self, n_in: int, n_par: int, n_out: int):
        self.q, self.p, self.out = np.zeros(n_in), np.zeros(max(n_par, 1)), np.zeros(n_out)
        self.pq, self.pp, self.pout = self.q.ctypes.data, self.p.ctypes.data, self.out.ctypes.data


class NativeFunction:
    """ctypes binding of ``<name>_one`` and ``<name>_many``.

    Safe to call from several threads at once: each thread gets its own buffers
    (ctypes releases the GIL during the call, so shared ones would mix answers).
    """

    def __init__(self, lib_path: Path, name: str, n_in: int, n_par: int, n_out: int,
                 defaults: np.ndarray):
        try:
            self._lib = ctypes.CDLL(str(lib_path))
        except OSError as exc:  # a file system mounted noexec, a library of another machine
            raise NativeBuildError(f"{lib_path}: the built library cannot be loaded ({exc}); "
                                   "set TREESPEC_CACHE to another folder") from None
        ptr = ctypes.c_void_p
        self._one = getattr(self._lib, f"{name}_one")
        self._one.argtypes = [ptr, ptr, ptr]
        self._one.restype = ctypes.c_int
        self._many = getattr(self._lib, f"{name}_many")
        self._many.argtypes = [ptr, ptr, ctypes.c_longlong, ptr, ctypes.c_longlong, ptr]
        self._many.restype = ctypes.c_longlong
        self.n_in, self.n_par, self.n_out = n_in, n_par, n_out
        self._defaults = np.zeros(max(n_par, 1))
        self._defaults[:n_par] = defaults
        self._defaults.flags.writeable = False
        self.defaults_ptr = self._defaults.ctypes.data
        self._local = threading.local()

    def buffers(self) -> _Buffers:
        """This thread's buffers (made on its first call)."""
        try:
            return self._local.b
        except AttributeError:
            self._local.b = _Buffers(self.n_in, self.n_par, self.n_out)
            return self._local.b

    def call(self, b: _Buffers, params_ptr: int) -> int:
        """Status of qd = f(b.q, params) into b.out (0 ok, 1 input, 2 result not finite)."""
        return self._one(b.pq, params_ptr, b.pout)

    def many(self, Q: np.ndarray, P: np.ndarray,
             threads: int = 1) -> tuple[np.ndarray, np.ndarray | None]:
        """Q (N, n_in); P (n_par,) shared or (N, n_par) per state -> (out (N, n_out), status).

        ``status`` is None when every state succeeded, else each state's status. With
        ``threads`` > 1 a batch of at least 2 x CHUNK states is split into that many
        consecutive parts (each at least CHUNK states), run at once on a shared pool:
        the C loop keeps its workspace on the stack, and ctypes lets go of the GIL.
        """
        Q = np.ascontiguousarray(Q, dtype=float)
        n = Q.shape[0]
        P = np.ascontiguousarray(P, dtype=float)
        # the C reads N x n_in values of Q and n_par (or N x n_par) of P: check before it does
        if Q.ndim != 2 or Q.shape[1] != self.n_in or P.shape not in ((self.n_par,),
                                                                      (n, self.n_par)):
            raise ValueError(f"many: Q {Q.shape} and P {P.shape} do not fit (N, {self.n_in}) "
                             f"and ({self.n_par},) or (N, {self.n_par})")
        stride = self.n_par if P.ndim == 2 else 0
        if P.size == 0:
            P = np.zeros(1)
        out = np.empty((n, self.n_out))
        status = np.empty(n, dtype=np.intc)
        parts = min(threads, n // CHUNK)
        if parts < 2:
            failed = self._many(Q.ctypes.data, P.ctypes.data, stride, out.ctypes.data, n,
                                status.ctypes.data)
            return out, (status if failed else None)
        bounds = np.linspace(0, n, parts + 1).astype(np.int64)
        f8, i4 = Q.itemsize, status.itemsize
        jobs = [_pool().submit(self._many, Q.ctypes.data + a * self.n_in * f8,
                               P.ctypes.data + a * stride * f8, stride,
                               out.ctypes.data + a * self.n_out * f8, b - a,
                               status.ctypes.data + a * i4)
                for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True)]
        failed = sum(job.result() for job in jobs)  # the arrays live until every part is done
        return out, (status if failed else None)


CHUNK = 2048  # the fewest states a batch's part runs, so a thread's start-up is < 5 %


@cache
def _pool():
    """The process's pool for batches: one worker per CPU this process may use."""
    from concurrent.futures import ThreadPoolExecutor

    return ThreadPoolExecutor(max_workers=usable_cpus(), thread_name_prefix="treespec-batch")


if hasattr(os, "register_at_fork"):  # a forked child has none of the pool's threads
    os.register_at_fork(after_in_child=_pool.cache_clear)


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity where the system reports it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)
