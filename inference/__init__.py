"""Inference backends compiled from a declared model: SIS (CenBC), decoupled MNSF (DecBC),
distributed per-link message passing (DisBC); resampling schemes.

``inference.compile(model, backend="sis" | "decoupled" | "distributed", particles=...)`` returns
a filter with ``init(prior)`` and ``step(observation, objects) -> Estimate``.
"""

from inference.base import Estimate, Prior, Surroundings
from inference.compile import BACKENDS, CompileError, compile_filter, model_roles, required_claims
from inference.decoupled import MNSF, InteractionGroup, group_interactions
from inference.distributed import DistributedFilter
from inference.resampling import RESAMPLERS, effective_sample_size, get_resampler
from inference.sis import JointStateFilter, WeightTerm

compile = compile_filter  # noqa: A001 - the name the design uses: inference.compile(model, ...)

__all__ = [
    "compile", "compile_filter", "BACKENDS", "CompileError", "model_roles", "required_claims",
    "Estimate", "Prior", "Surroundings", "JointStateFilter", "WeightTerm", "DistributedFilter",
    "MNSF", "InteractionGroup", "group_interactions", "RESAMPLERS", "get_resampler", "effective_sample_size",
]
