"""The DQN update of all stacked agents as one compiled C loop over networks (``algo.update=native``).

``dqn_kernel.c`` does for each network in turn what :class:`~boxpush.learners.dqn_update.FusedDQNUpdate`
and ``torch._fused_adam_`` do for all networks at once: forward, squared TD error against the stored
targets, backward, Adam. One network's activations and gradients stay in cache from its first product to
its Adam step, and its minibatch is read from the replay memory's rows in place; the PyTorch update moves
every activation and gradient of all networks through memory several times (docs/benchmarks.md has the
profile). Same algorithm, other float32 rounding: tests/test_learners.py holds it to the per-agent
PyTorch reference over consecutive updates.

Why C and not a PyTorch extension: the kernel needs no PyTorch headers, so a plain ``cc`` builds it in
about a second and ``ctypes`` calls it (which releases the GIL, so threads can share the networks).
It is compiled on first use for this machine's CPU into ``~/.cache/boxpush`` (or ``$BOXPUSH_CACHE``; a
temporary folder where neither is writable), under a name that hashes the source, the flags, the compiler
and the CPU, so a cluster with mixed nodes keeps one build per CPU; concurrent jobs write it atomically, and
a damaged file (truncated, emptied) fails its recorded checksum and is built again.

Builds (``ISAS``): on x86-64 ``avx512`` (AVX-512 CPUs: 16-float vectors) and ``avx2`` (``-mno-avx512f``:
8-float vectors, what an AVX2-only CPU gets, and what an AVX-512 CPU can build and run too, so that both are
tested on one machine); ``neon`` on ARM64 (``-mcpu=native``) and ``generic`` elsewhere (no CPU flags). The
best one this CPU runs is used unless ``$BOXPUSH_KERNEL_ISA`` names another it runs.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

from .qnet import PARAM_NAMES

SOURCE = Path(__file__).with_name("dqn_kernel.c")
COMMON_FLAGS = ("-O3", "-fno-math-errno", "-shared", "-fPIC")
# per build: the flags, and the CPU features it needs (from /proc/cpuinfo's flags)
ISAS = {
    "avx512": (("-march=native", "-mprefer-vector-width=512"), ("avx512f", "avx2", "fma")),
    "avx2": (("-march=native", "-mno-avx512f"), ("avx2", "fma")),
    # (without AVX the 32-byte vectors become register pairs; every function taking one is inlined, so
    # GCC's note on how such vectors would be passed between functions does not apply)
    "neon": (("-mcpu=native", "-Wno-psabi"), ()),
    "generic": (("-Wno-psabi",), ()),
}
ISA_ENV = "BOXPUSH_KERNEL_ISA"
_P8 = ctypes.c_void_p * 8


class UpdateArgs(ctypes.Structure):
    """``boxpush_dqn_args`` of dqn_kernel.c, field for field (its docstring there says what each is);
    :func:`_load` checks the two layouts agree."""

    _fields_ = [
        *((k, ctypes.c_int) for k in ("B", "O", "H1", "H2", "A")),
        *((k, _P8) for k in ("params", "exp_avg", "exp_avg_sq", "grad_out", "tparams")),
        *(
            (k, ctypes.c_void_p)
            for k in (
                "obs",
                "rows",
                "action",
                "target",
                "cells",
                "new_obs",
                "new_row",
                "new_cell",
                "new_reward",
                "new_discount",
                "act_q",
                "loss",
            )
        ),
        *((k, ctypes.c_float) for k in ("beta1", "beta2", "eps", "step_size", "bias_correction2_sqrt")),
    ]


def _cpu_signature() -> str:
    """What ``-march=native`` depends on: the CPU's model name and feature flags."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        wanted = [ln for ln in lines if ln.startswith(("model name", "flags", "Features", "CPU part"))]
        return "\n".join(dict.fromkeys(wanted))
    except OSError:
        return platform.processor() or platform.machine()


def _cpuinfo() -> dict[str, str]:
    """The first processor's entries of /proc/cpuinfo (none where there is no such file)."""
    try:
        block = Path("/proc/cpuinfo").read_text().split("\n\n")[0]
    except OSError:
        return {}
    return {k.strip(): v.strip() for k, v in (ln.split(":", 1) for ln in block.splitlines() if ":" in ln)}


def cpu_description() -> str:
    """The CPU's model name, family and model numbers (a VM may name only the vendor's line) and the widest
    vector ISA it runs, e.g. ``AMD EPYC (family 23, model 1; AVX2 + FMA)``."""
    info = _cpuinfo()
    model = info.get("model name") or platform.processor() or platform.machine()
    family = f"family {info['cpu family']}, model {info['model']}; " if "cpu family" in info and "model" in info else ""
    flags = _cpu_flags()
    isa = (
        "AVX-512"
        if "avx512f" in flags
        else "AVX2 + FMA"
        if {"avx2", "fma"} <= flags
        else "NEON"
        if platform.machine().lower() in ("aarch64", "arm64")
        else "no AVX2"
    )
    return f"{model} ({family}{isa})"


def machine_summary() -> str:
    """One line for a benchmark's header: the CPU, torch's CPU dispatch and the kernel build in use."""
    dll, reason = _load()
    kernel = f"{dll.isa} build ({dll.vector_width}-float vectors)" if dll is not None else f"not available ({reason})"
    return (
        f"machine: {cpu_description()}, {os.cpu_count()} cores; torch {torch.__version__} (CPU dispatch "
        f"{torch.backends.cpu.get_cpu_capability()}); native kernel: {kernel}"
    )


def _cpu_flags() -> set[str]:
    return set(_cpuinfo().get("flags", "").split())


def isas() -> list[str]:
    """The kernel builds this CPU runs, fastest first (x86-64: ``avx512`` where the CPU has AVX-512, then
    ``avx2``; ARM64: ``neon``; else ``generic``)."""
    machine = platform.machine().lower()
    if machine in ("x86_64", "amd64"):
        flags = _cpu_flags()
        found = [name for name in ("avx512", "avx2") if set(ISAS[name][1]) <= flags]
        return found or ["generic"]
    return ["neon"] if machine in ("aarch64", "arm64") else ["generic"]


def default_isa() -> str:
    """``$BOXPUSH_KERNEL_ISA`` if set (it must be one this CPU runs), else the fastest build this CPU runs."""
    wanted, here = os.environ.get(ISA_ENV, "").strip(), isas()
    if wanted and wanted not in here:
        raise ValueError(f"{ISA_ENV}={wanted} is not a kernel build this CPU runs (choose from {', '.join(here)})")
    return wanted or here[0]


def _private_tmp() -> Path | None:
    """A temporary folder for the build that only this user can write (another user's library there would
    run as this user), or None."""
    if not hasattr(os, "getuid"):
        return None
    path = Path(tempfile.gettempdir()) / f"boxpush-{os.getuid()}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.stat()
    except OSError:
        return None
    return path if st.st_uid == os.getuid() and not st.st_mode & 0o022 else None


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _intact(lib: Path) -> bool:
    """The built file is whole: its checksum, written beside it after the build, matches (a truncated
    library would crash the process with a bus error when loaded, an empty one fail for good)."""
    try:
        return lib.with_suffix(".sha256").read_text().strip() == _sha256(lib)
    except OSError:
        return False


def _load(profile: bool = False, isa: str | None = None) -> tuple[ctypes.CDLL | None, str]:
    """The loaded kernel and ``""``, or ``None`` and why it is not available. ``profile``: the build that
    counts each part's cycles (``benchmarks/update_profile.py --native``); ``isa``: one of :func:`isas`
    (default: :func:`default_isa`, read at each call)."""
    try:
        return _build(profile, isa or default_isa())
    except ValueError as e:
        return None, str(e)


@functools.cache
def _build(profile: bool, isa: str) -> tuple[ctypes.CDLL | None, str]:
    """:func:`_load` for one build, once per process."""
    if isa not in isas():
        return None, f"the {isa} build does not run on this CPU (it runs {', '.join(isas())})"
    cc = _compiler()
    if cc is None:
        return None, "no C compiler found (set CC or install cc/gcc/clang)"
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as e:
        return None, f"the C compiler {cc} does not run: {e}"
    flags = COMMON_FLAGS + ISAS[isa][0] + (("-DBOXPUSH_PROFILE",) if profile else ())
    key = hashlib.sha256("\0".join([SOURCE.read_text(), *flags, version, _cpu_signature()]).encode()).hexdigest()[:16]
    caches = [
        c for c in (Path(os.environ.get("BOXPUSH_CACHE") or Path.home() / ".cache" / "boxpush"), _private_tmp()) if c
    ]
    name = f"dqn_kernel-{isa}-{key}.so"
    found = [c / name for c in caches if (c / name).exists() and _intact(c / name)]
    lib = found[0] if found else None
    for cache in caches if lib is None else ():  # the home cache, or a private temporary one where home is read-only
        try:
            cache.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=cache, suffix=".so.tmp")
        except OSError:
            continue
        os.close(fd)
        lib = cache / name
        try:
            done = subprocess.run(
                [cc, *flags, "-o", tmp, str(SOURCE), "-lm"], capture_output=True, text=True, timeout=300
            )
            if done.returncode:
                message = done.stderr.strip() or f"exit {done.returncode}"
                warnings.warn(f"{cc} could not build {SOURCE.name} ({' '.join(flags)}):\n{message}", stacklevel=2)
                return None, f"{cc} could not build {SOURCE.name}: {message.splitlines()[-1]}"
            digest = _sha256(Path(tmp))
            sums = Path(tmp).with_suffix(".sha256.tmp")
            sums.write_text(digest)
            os.replace(tmp, lib)  # atomic: another job may be building the same file (the same bytes)
            os.replace(sums, lib.with_suffix(".sha256"))
        except (OSError, subprocess.SubprocessError) as e:
            return None, f"building {SOURCE.name} failed: {e}"
        finally:
            Path(tmp).unlink(missing_ok=True)
            Path(tmp).with_suffix(".sha256.tmp").unlink(missing_ok=True)
        break
    if lib is None:
        return None, f"no writable folder for the built kernel ({', '.join(map(str, caches))})"
    try:
        dll = ctypes.CDLL(str(lib))
    except OSError as e:
        return None, f"the built kernel does not load: {e}"
    dll.path, dll.isa = lib, isa
    layout = (ctypes.c_long * 2)()
    dll.boxpush_dqn_args_layout(layout)
    if tuple(layout) != (ctypes.sizeof(UpdateArgs), UpdateArgs.beta1.offset):
        return None, f"the built kernel's argument struct ({tuple(layout)}) does not match native.py's UpdateArgs"
    fn = dll.boxpush_dqn_update
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(UpdateArgs)]
    fn.restype = ctypes.c_int
    fn = dll.boxpush_dueling_q
    fn.argtypes = [ctypes.c_int] * 7 + [_P8] + [ctypes.c_void_p] * 3
    fn.restype = ctypes.c_int
    dll.boxpush_vector_width.restype = ctypes.c_int
    dll.vector_width = dll.boxpush_vector_width()
    return dll, ""


def unavailable_reason(hidden=(64, 128), n_actions: int = 6, isa: str | None = None) -> str:
    """Why the native update cannot serve these layer sizes here (with the build ``isa``, default
    :func:`default_isa`), or ``""`` if it can."""
    if any(int(h) % 16 for h in hidden):
        return f"its kernel needs hidden widths that are multiples of 16, got {list(hidden)}"
    if 1 + n_actions > 16:
        return f"its kernel needs at most 15 actions, got {n_actions}"
    return _load(False, isa)[1]


_pools: dict[int, ThreadPoolExecutor] = {}


def _over_networks(fn, G: int, *args) -> None:
    """``fn(g_lo, g_hi, *args)`` over networks [0, G), split over ``torch.get_num_threads()`` threads (the
    networks are independent; ctypes releases the GIL)."""
    threads = max(1, min(torch.get_num_threads(), G))
    if threads == 1:
        codes = [fn(0, G, *args)]
    else:
        pool = _pools.get(threads) or _pools.setdefault(threads, ThreadPoolExecutor(threads))
        bounds = [G * i // threads for i in range(threads + 1)]
        codes = list(pool.map(lambda i: fn(bounds[i], bounds[i + 1], *args), range(threads)))
    if any(codes):
        raise MemoryError("the native kernel could not allocate its scratch memory")


def _check(*tensors: torch.Tensor, dtype: torch.dtype = torch.float32) -> None:
    if not all(t.is_contiguous() for t in tensors):
        raise ValueError("the native kernels read contiguous tensors only")
    if any(t.dtype != dtype for t in tensors):
        raise TypeError(f"the native kernels read {dtype} here, got {sorted({str(t.dtype) for t in tensors})}")


def _within(index: torch.Tensor, size: int, what: str) -> None:
    """The C kernels do not check their indices: an index out of range stops here, not in a segfault."""
    if index.numel() and (int(index.min()) < 0 or int(index.max()) >= size):
        raise IndexError(f"{what} lies outside [0, {size})")


@torch.no_grad()
def dueling_q(
    params, architecture: dict, obs: torch.Tensor, rows: torch.Tensor, isa: str | None = None
) -> torch.Tensor:
    """Q-values ``[G, M, actions]`` of the G stacked networks ``params`` (name → ``[*group, ...]``, as
    ``StackedDuelingQNet.params()``) for observations ``obs[rows[g, m]]`` (``obs`` ``[*, obs_size]``): the
    forward of :func:`~boxpush.learners.qnet.dueling_forward` and ``q_from_heads``, one network at a time
    (``isa``: the kernel build, default :func:`default_isa`)."""
    fn = _load(False, isa)[0].boxpush_dueling_q
    tensors = [params[k].detach() for k in PARAM_NAMES]
    obs = obs.reshape(-1, architecture["obs_size"])
    _check(obs, *tensors)
    _check(rows, dtype=torch.int64)
    _within(rows, len(obs), "an observation's row")
    G, M = rows.shape
    if G != tensors[0].shape[:-2].numel():
        raise ValueError(f"{G} rows of indices for {tensors[0].shape[:-2].numel()} networks")
    n_actions = architecture["n_actions"]
    q = torch.empty(G, M, n_actions, dtype=torch.float32)
    h1, h2 = architecture["hidden"]
    _over_networks(
        fn,
        G,
        M,
        architecture["obs_size"],
        h1,
        h2,
        n_actions,
        _P8(*[t.data_ptr() for t in tensors]),
        obs.data_ptr(),
        rows.data_ptr(),
        q.data_ptr(),
    )
    return q


class NativeDQNUpdate:
    """One step (loss, gradients, Adam) of every network of ``qnet`` under ``optimizer`` (a fused
    ``torch.optim.Adam`` over exactly ``qnet``'s eight stacked parameters), the moments kept in the
    optimizer's own state so that checkpoints, ``load_state_dict`` and a switch to another update are
    unchanged. ``write_grads``: also leave each network's gradient in ``.grad`` (for tests; training does
    not read it). ``isa``: the kernel build (:func:`isas`; default :func:`default_isa`)."""

    def __init__(self, qnet, optimizer: torch.optim.Adam, profile: bool = False, isa: str | None = None):
        reason = unavailable_reason(qnet.hidden, qnet.n_actions, isa) or _load(profile, isa)[1]
        if reason:
            raise RuntimeError(f"algo.update=native is not available: {reason}")
        self.qnet, self.optimizer = qnet, optimizer
        self.lib = _load(profile, isa)[0]
        self.fn = self.lib.boxpush_dqn_update
        self.write_grads = False

    def _state(self, params: list[torch.Tensor]) -> list[dict]:
        """Adam's per-parameter state, created as ``Adam(fused=True)`` creates it on its first step."""
        (group,) = self.optimizer.param_groups
        if sorted(map(id, group["params"])) != sorted(map(id, params)):
            raise RuntimeError("the native update needs an optimizer over exactly the Q-networks' parameters")
        if group["weight_decay"] or group["amsgrad"] or group["maximize"] or not group.get("fused"):
            raise RuntimeError("the native update implements fused Adam without weight decay, AMSGrad or maximize")
        state = self.optimizer.state
        for p in params:
            if not state[p]:
                state[p] = {
                    "step": torch.zeros((), dtype=torch.float32),
                    "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                    "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                }
        return [state[p] for p in params]

    @torch.no_grad()
    def __call__(
        self,
        obs: torch.Tensor,
        rows: torch.Tensor,
        action: torch.Tensor,
        target: torch.Tensor,
        cells: torch.Tensor | None = None,
        newest: dict | None = None,
        act_q: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Network g's sample b is the observation ``obs[rows[g, b]]`` (``obs`` ``[*, O]``, e.g. the replay
        memory's rows), with ``action[g, b]`` and TD target ``target[g, b]``, or ``target.view(-1)[cells[g, b]]``
        when ``cells`` is given (``target`` then being the memory's stored targets). Returns each network's
        mean squared TD error ``[G]`` before its step.

        ``newest``: first write the TD target of the newest stored step under network g's target network,
        ``target.view(-1)[cell[g]] = reward[g] + discount[g] · max_a Q_target(obs[row[g]], a)``, from
        ``{"params": target parameters (name → [*group, ...]), "obs", "row", "cell", "reward", "discount"}``:
        the work of ``FusedDQNUpdate.stored_targets`` for one step, done while network g is in cache. With
        it, ``act_q`` ``[G, actions]`` (optional) receives network g's Q-values of ``obs[row[g]]`` after its
        step: what acting on the next step asks unless the episode restarted."""
        q = self.qnet
        params = [getattr(q, k) for k in PARAM_NAMES]
        states = self._state(params)
        G, B = rows.shape
        obs = obs.reshape(-1, q.obs_size)
        _check(obs, target, *params, *(s[m] for s in states for m in ("exp_avg", "exp_avg_sq")))
        _check(rows, action, dtype=torch.int64)
        if rows.shape != action.shape or (cells is None and target.shape != rows.shape):
            raise ValueError(
                f"rows {tuple(rows.shape)}, actions {tuple(action.shape)} and targets {tuple(target.shape)} must match"
            )
        _within(rows, len(obs), "a sample's row")
        _within(action, q.n_actions, "an action")
        if cells is not None:
            _check(cells, dtype=torch.int64)
            _within(cells, target.numel(), "a sample's target cell")
        tparams, new = _P8(), [None] * 5
        if newest is not None:
            t = [newest["params"][k].detach() for k in PARAM_NAMES]
            new_obs = newest["obs"].reshape(-1, q.obs_size)
            parts = [
                newest[k].to(dtype).contiguous()
                for k, dtype in (
                    ("row", torch.int64),
                    ("cell", torch.int64),
                    ("reward", torch.float32),
                    ("discount", torch.float32),
                )
            ]
            _check(new_obs, *t)
            _within(parts[0], len(new_obs), "the newest step's row")
            _within(parts[1], target.numel(), "the newest step's target cell")
            tparams = _P8(*[x.data_ptr() for x in t])
            new = [new_obs.data_ptr(), *(x.data_ptr() for x in parts)]
        if act_q is not None:
            if newest is None or act_q.shape != (G, q.n_actions) or not act_q.is_contiguous():
                raise ValueError(f"act_q must be a contiguous [{G}, {q.n_actions}] tensor, and comes with newest")
        (group,) = self.optimizer.param_groups
        steps = [s["step"] for s in states]
        torch._foreach_add_(steps, 1)  # as Adam does before its kernel
        step = float(steps[0])
        beta1, beta2 = group["betas"]
        loss = torch.empty(G, dtype=torch.float32)
        grads = [None] * 8
        if self.write_grads:
            for p in params:
                if p.grad is None or p.grad.shape != p.shape:
                    p.grad = torch.empty_like(p)
            grads = [p.grad.data_ptr() for p in params]
        args = UpdateArgs(
            B,
            q.obs_size,
            q.hidden[0],
            q.hidden[1],
            q.n_actions,
            _P8(*[p.data_ptr() for p in params]),
            _P8(*[s["exp_avg"].data_ptr() for s in states]),
            _P8(*[s["exp_avg_sq"].data_ptr() for s in states]),
            _P8(*grads),
            tparams,
            obs.data_ptr(),
            rows.data_ptr(),
            action.data_ptr(),
            target.data_ptr(),
            None if cells is None else cells.data_ptr(),
            *new,
            None if act_q is None else act_q.data_ptr(),
            loss.data_ptr(),
            beta1,
            beta2,
            group["eps"],
            group["lr"] / (1 - beta1**step),
            (1 - beta2**step) ** 0.5,
        )
        _over_networks(self.fn, G, ctypes.byref(args))
        return loss
