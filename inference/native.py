"""The fused SIS step as native code: ``inference/kernels/sis_step.c``, built when pgm-snake is installed.

The C source is the step of :mod:`inference.fused` written as plain loops over particles (no
per-operation overhead, the transcendental functions vectorised by glibc's libmvec). ``pip
install`` (``make test`` / ``make demo``) compiles it once, with ``-O3 -march=native``, into the
optional extension ``inference._sis_step`` (``setup.py``); this module loads that library with
:mod:`ctypes` and checks that it was built from the source beside it (the source's digest is
compiled in). It runs on the CPU in float32; the random numbers still come from the filter's
``torch.Generator``. Nothing is compiled at run time.

Where the install could not build it (no C compiler, no libmvec), :func:`load_kernel` raises
:class:`NativeKernelUnavailable`, which says so; ``fused=True`` then uses the compiled torch
program instead. Its numbers are checked against the generic step at random values of every
parameter (``tests/inference/test_fused.py``).
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import platform
from functools import lru_cache
from pathlib import Path

import torch

from inference.base import Surroundings
from inference.fused import FusedPlan, NearPairs

__all__ = ["NativeKernelUnavailable", "NativeStep", "load_kernel", "kernel_source", "library_path", "source_digest"]

_SOURCE = Path(__file__).with_name("kernels") / "sis_step.c"
_EXTENSION = "inference._sis_step"
_ABI = 3


class NativeKernelUnavailable(RuntimeError):
    """The native step cannot be built or loaded here (the message says why)."""


class _Plan(ctypes.Structure):
    _fields_ = [(name, ctypes.c_int32) for name in ("n", "links", "dim", "rounds", "stratified", "has_input", "measurement",
                                                    "mnsf")] + [
        (name, ctypes.c_float) for name in ("ess_threshold", "speed_gain", "speed_offset", "turn_gain", "horizon", "omega", "phase_lag",
                                            "link_length", "sigma_a", "sigma_r", "alpha_r", "max_exp", "sigma_m",
                                            "particle_var", "sigma_o", "sigma_c", "reach")]


class _Groups(ctypes.Structure):
    """The MNSF's interaction groups of a step (``Groups`` in the C source)."""

    _fields_ = [(name, ctypes.c_int32) for name in ("n_objects", "n_pairs", "n_groups")] + [
        (name, ctypes.c_void_p) for name in ("obj_x", "obj_y", "obj_r", "first", "pair_obj", "pair_a", "pair_b",
                                             "group_start", "term")]


def kernel_source() -> str:
    return _SOURCE.read_text()


def source_digest() -> str:
    """The first 16 hex digits of the C source's SHA-256 (what ``setup.py`` compiles into the library)."""
    return hashlib.sha256(_SOURCE.read_bytes()).hexdigest()[:16]


def library_path() -> Path | None:
    """Where the install put the native step (None when it was not built)."""
    spec = importlib.util.find_spec(_EXTENSION)
    return Path(spec.origin) if spec is not None and spec.origin else None


_REBUILD = "reinstall pgm-snake with a C compiler and glibc's libmvec present (`pip install -e .`, or `make test`)"


@lru_cache(maxsize=1)
def load_kernel() -> ctypes.CDLL:
    """Load the native step the install built; raises :class:`NativeKernelUnavailable` saying why not."""
    if platform.system() != "Linux":
        raise NativeKernelUnavailable(f"the native step is built for Linux with glibc's libmvec, not {platform.system()}")
    lib_path = library_path()
    if lib_path is None:
        raise NativeKernelUnavailable(f"the native step was not built when pgm-snake was installed; {_REBUILD}")
    try:
        lib = ctypes.CDLL(str(lib_path))
    except OSError as e:
        raise NativeKernelUnavailable(f"loading {lib_path} failed: {e}; {_REBUILD}") from None
    if lib.pgm_sis_abi() != _ABI:
        raise NativeKernelUnavailable(f"{lib_path} has ABI {lib.pgm_sis_abi()}, expected {_ABI}; {_REBUILD}")
    lib.pgm_sis_source_digest.restype = ctypes.c_char_p
    built = lib.pgm_sis_source_digest().decode()
    if built != source_digest():
        raise NativeKernelUnavailable(f"{lib_path} was built from another version of {_SOURCE.name} "
                                      f"(digest {built}, the source's {source_digest()}); {_REBUILD}")
    P = ctypes.c_void_p
    lib.pgm_sis_step.restype = ctypes.c_int32
    lib.pgm_sis_step.argtypes = [ctypes.POINTER(_Plan), P, P, P, P, P, ctypes.c_int32, P, ctypes.c_int32, P,
                                 ctypes.c_int32, P, P, P, P, ctypes.POINTER(_Groups), P, P, P, P, P, P, P, P, P, P]
    lib.pgm_sis_work_floats.restype = lib.pgm_sis_work_ints.restype = ctypes.c_int64
    lib.pgm_sis_work_floats.argtypes = lib.pgm_sis_work_ints.argtypes = [ctypes.POINTER(_Plan)]
    return lib


class NativeStep(NearPairs):
    """Runs :func:`inference.fused._step`'s model through the native kernel (CPU, float32)."""

    def __init__(self, plan: FusedPlan, input_term=None, dtype: torch.dtype = torch.float32,
                 device: torch.device | str = "cpu"):
        device = torch.device(device)
        if device.type != "cpu" or dtype != torch.float32:
            raise NativeKernelUnavailable(f"the native step runs on the CPU in float32, not {device} {dtype}")
        if plan.geometry is not None and plan.dim != 2:
            raise NativeKernelUnavailable(f"the input factor needs the state (amplitude, offset), dim 2, not {plan.dim}")
        self.lib = load_kernel()
        self.plan, self.input_term = plan, input_term
        geo = plan.geometry
        g = dict(speed_gain=geo.speed_gain, speed_offset=geo.speed_offset, turn_gain=geo.turn_gain, horizon=geo.horizon, omega=geo.omega,
                 phase_lag=geo.phase_lag, link_length=geo.link_length) if geo is not None else {}
        kind = {None: 0, "bhattacharyya": 1, "gaussian": 2}[plan.measurement]
        self._plan = _Plan(n=plan.n, links=plan.links, dim=plan.dim, rounds=plan.rounds, stratified=int(plan.stratified),
                           has_input=int(geo is not None), measurement=kind, ess_threshold=plan.ess_threshold,
                           sigma_a=plan.sigma_a, sigma_r=plan.sigma_r, alpha_r=plan.alpha_r, max_exp=60.0,
                           sigma_m=plan.sigma_m, particle_var=plan.particle_var, sigma_o=plan.sigma_o,
                           mnsf=int(plan.mnsf), sigma_c=plan.sigma_c, reach=plan.reach, **g)
        self._plan_ref = ctypes.byref(self._plan)
        self._ws = torch.empty(int(self.lib.pgm_sis_work_floats(self._plan_ref)), dtype=torch.float32)
        self._iws = torch.empty(int(self.lib.pgm_sis_work_ints(self._plan_ref)), dtype=torch.int64)
        self._cdf = torch.empty(plan.n, dtype=torch.float64)
        self._sigma = torch.tensor(plan.sigma, dtype=torch.float32)
        self._offsets = (plan.rounds, plan.n if plan.stratified else 1)
        self._zeros_q = torch.zeros(plan.links, plan.dim)
        self._no_pairs = (torch.zeros(0, dtype=torch.int64), torch.zeros(0), torch.zeros(0), torch.zeros(0))
        self._fixed = [t.data_ptr() for t in (self._ws, self._cdf, self._iws)]
        #: bytes of the kernel's working memory, allocated once (the step allocates only its outputs)
        self.scratch_bytes = sum(t.numel() * t.element_size() for t in (self._ws, self._cdf, self._iws))

    def last_log_factor(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(proposed particles ``[N, L, D]``, their log-factors ``[N]``) of the last step, from the
        kernel's scratch (for checks; NaN and +inf already mapped to -inf)."""
        m = self.plan.n * self.plan.links * self.plan.dim
        return self._ws[:m].reshape(self.plan.n, self.plan.links, self.plan.dim).clone(), self._ws[m: m + self.plan.n].clone()

    def _groups(self, s: Surroundings, x_old: torch.Tensor | None = None):
        """The MNSF's groups for this step as a ``_Groups`` (None: no interacting object), from
        :meth:`inference.decoupled.MNSF.groups_for` (which also sets its ``last_groups``)."""
        mnsf = self.input_term.mnsf
        if not s.obstacles.numel():
            mnsf.last_groups = []
            return None
        if s.link_xy.shape[0] != self.plan.links + 1:
            raise ValueError(f"the surroundings have {s.link_xy.shape[0]} links; the filter's state has "
                             f"{self.plan.links} joints ({self.plan.links + 1} links)")
        groups, objs, first, pair_obj, pair_a, pair_b, _ = mnsf.groups_for(self.input_term.mask(s, x_old), self.plan.links)
        if not groups:
            return None
        starts = [0]
        for g in groups:
            starts.append(starts[-1] + len(g.objects))
        xy = s.obstacles.index_select(0, objs).to(torch.float32)
        keep = [xy[:, 0].contiguous(), xy[:, 1].contiguous(), s.radii.index_select(0, objs).to(torch.float32).contiguous(),
                first.contiguous(), pair_obj.contiguous(), pair_a.contiguous(), pair_b.contiguous(),
                torch.tensor(starts, dtype=torch.int64), torch.empty(len(objs) * self.plan.n)]
        out = _Groups(len(objs), pair_obj.numel(), len(groups), *(t.data_ptr() for t in keep))
        out._keep = keep  # the arrays live as long as the struct that points at them
        return out

    def _format(self, found: tuple[torch.Tensor, ...] | None) -> tuple[torch.Tensor, ...]:
        if found is None:
            return self._no_pairs
        li, *rest = found
        return (li.contiguous(), *(t.to(torch.float32).contiguous() for t in rest))

    def __call__(self, x: torch.Tensor, log_w: torch.Tensor, generator: torch.Generator,
                 observation: torch.Tensor | None, objects: Surroundings | None):
        plan = self.plan
        n, L, D = plan.n, plan.links, plan.dim
        # the kernel reads raw memory: shapes and dtypes are checked here, never assumed
        if tuple(x.shape) != (n, L, D) or tuple(log_w.shape) != (n,):
            raise ValueError(f"particles must be [{n}, {L}, {D}] and log-weights [{n}], got {tuple(x.shape)} and {tuple(log_w.shape)}")
        if observation is not None and tuple(observation.shape) != (L, D):
            raise ValueError(f"observation must be [{L}, {D}], got {tuple(observation.shape)}")
        x, log_w = x.to(torch.float32).contiguous(), log_w.to(torch.float32).contiguous()
        noise = torch.randn(x.shape, generator=generator, dtype=torch.float32)
        offsets = torch.rand(self._offsets, generator=generator, dtype=torch.float32)
        q = self._zeros_q if observation is None else observation.to(torch.float32).contiguous()
        if plan.geometry is not None and objects is not None:
            s = objects
            hx, hy = s.link_xy[0].tolist()
            tx, ty = (0.0, 0.0) if s.target is None else s.target.tolist()
            yaw = s.link_yaw.to(torch.float32).contiguous()
            if plan.mnsf:
                pairs, groups = self._no_pairs, self._groups(s, x)
            else:
                pairs, groups = self._pairs(s, x), None
            t_on = float(s.target is not None)
            clock = float(s.time)
        else:
            hx = hy = tx = ty = clock = t_on = 0.0
            yaw, pairs, groups = self._zeros_q[0, :1], self._no_pairs, None
            if plan.mnsf:
                self.input_term.mnsf.last_groups = []
        scalars = torch.tensor([hx, hy, clock, tx, ty, float(observation is not None), t_on])
        state = torch.empty(L, D)
        est_x, next_x = torch.empty(n, L, D), torch.empty(n, L, D)
        est_lw, next_lw = torch.empty(n), torch.empty(n)
        out = torch.empty(3)
        ws, cdf, iws = self._fixed
        rc = self.lib.pgm_sis_step(
            self._plan_ref, x.data_ptr(), log_w.data_ptr(), noise.data_ptr(), offsets.data_ptr(), self._sigma.data_ptr(),
            self._sigma.numel(), scalars.data_ptr(), yaw.numel(), yaw.data_ptr(), pairs[0].numel(), pairs[0].data_ptr(),
            pairs[1].data_ptr(), pairs[2].data_ptr(), pairs[3].data_ptr(), None if groups is None else ctypes.byref(groups),
            q.data_ptr(), ws, cdf, iws,
            state.data_ptr(), est_x.data_ptr(), est_lw.data_ptr(), next_x.data_ptr(), next_lw.data_ptr(), out.data_ptr())
        if rc:
            raise RuntimeError(f"native SIS step failed with code {rc} (plan {plan})")
        ess, resampled, dead = out.tolist()
        return state, ess, est_x, est_lw, next_x, next_lw, int(dead)
