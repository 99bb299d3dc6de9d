"""Training the learned densities: MC dropout (Gal and Ghahramani) and a Pyro BNN, one interface.

Both fit a heteroscedastic Gaussian ``p(y | x) = N(y; x + r(x), diag s(x)^2)`` by maximum
likelihood ((4.21), (5.18)) on standardised inputs and residuals ``y - x``, and both give the
predictive moments the filters use (:class:`models.learned.MomentTable`):

- ``variant="dropout"``: a network with dropout on the inputs and the hidden layers, kept on at
  test time; weight decay from the prior length scale, ``lambda = l^2 (1 - p) / (2 N)`` (Gal's
  recipe, the precision being the network's own variance head); the dropout rate and length
  scale are chosen on a validation split (:func:`fit`). Masks are drawn from an explicit
  ``torch.Generator``: same seed, same network, same moments.
- ``variant="pyro"``: a ``PyroModule`` with Normal priors on every weight, an ``AutoNormal``
  guide, trained by SVI (``Trace_ELBO``, minibatches scaled to the data set); the moments from
  draws of the guide (``pyro.set_rng_seed`` from the same seed).

The predictive moments combine the passes: ``mean = E[mu]``, ``var = E[s^2] + Var[mu]``.

>>> import torch
>>> g = torch.Generator().manual_seed(0)
>>> x = torch.rand(2000, 2, generator=g)
>>> y = 0.8 * x + 0.05 * torch.randn(2000, 2, generator=g)
>>> res = fit(x[:1500], y[:1500], x[1500:], y[1500:], variant="dropout", hidden=(32, 32), epochs=20, seed=0,
...           rates=(0.05,), length_scales=(0.01,))
>>> s = score(res.moments, x[1500:], y[1500:])
>>> s["log_lik"] > 1.0 and 0.85 < s["coverage_95"] < 1.0
True
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn

from models.densities import normal_log_prob

__all__ = ["DropoutNet", "FitResult", "fit", "score", "coverage_curve", "VARIANTS", "gaussian_log_lik", "gaussian_head",
           "mc_dropout"]

VARIANTS = ("dropout", "pyro")
Moments = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


def gaussian_log_lik(y: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Per-sample ``log N(y; mean, diag std^2)``, summed over the last axis (the toolkit's one
    Gaussian, :func:`models.densities.normal_log_prob`)."""
    return normal_log_prob(y, mean, std).sum(-1)


def gaussian_head(out: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A network's raw output ``[..., 2D]`` -> the Gaussian's mean and std ``[..., D]`` on the scale
    ``scale`` around ``loc``: ``loc + scale * out[:D]``, ``scale * (softplus(out[D:]) + 1e-3)``."""
    d = out.shape[-1] // 2
    return loc + scale * out[..., :d], scale * (torch.nn.functional.softplus(out[..., d:]) + 1e-3)


def mc_dropout(h: torch.Tensor, p: float, generator: torch.Generator | None) -> torch.Tensor:
    """Dropout with rate ``p`` (kept at test time: MC dropout), masks from ``generator``."""
    if p == 0.0:
        return h
    return h * torch.bernoulli(torch.full_like(h, 1.0 - p), generator=generator) / (1.0 - p)


class _Standard(nn.Module):
    """The data's location and scale, kept with the network (buffers)."""

    def __init__(self, x: torch.Tensor, r: torch.Tensor):
        super().__init__()
        self.register_buffer("x_loc", x.mean(0))
        self.register_buffer("x_scale", x.std(0).clamp_min(1e-6))
        self.register_buffer("r_loc", r.mean(0))
        self.register_buffer("r_scale", r.std(0).clamp_min(1e-6))


class DropoutNet(nn.Module):
    """ReLU layers ``hidden`` with dropout ``p`` on the input and every hidden layer; heads for the
    standardised residual's mean and log-std. :meth:`forward` draws the masks from ``generator``
    (the training loop's and the moments' alike)."""

    def __init__(self, x: torch.Tensor, y: torch.Tensor, hidden: Sequence[int], p: float):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"the dropout rate must be in [0, 1), got {p}")
        self.p = float(p)
        self.standard = _Standard(x, y - x)
        dims = [x.shape[1], *hidden]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:], strict=False))
        self.head = nn.Linear(dims[-1], 2 * y.shape[1])

    def _drop(self, h: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        return mc_dropout(h, self.p, generator)

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.standard
        h = self._drop((x - s.x_loc) / s.x_scale, generator)
        for layer in self.layers:
            h = self._drop(torch.relu(layer(h)), generator)
        return gaussian_head(self.head(h), x + s.r_loc, s.r_scale)


def _combine(means: torch.Tensor, stds: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Passes ``[T, P, D]`` -> predictive mean and std ``[P, D]`` (``E[s^2] + Var[mu]``)."""
    mean = means.mean(0)
    var = (stds * stds).mean(0) + means.var(0, unbiased=False)
    return mean, var.sqrt()


@dataclass
class FitResult:
    """A trained density: its predictive ``moments``, the chosen hyperparameters, the learning
    curve (per epoch: training loss and validation log-likelihood per sample), the candidates'
    validation scores, and the network (``state`` holds its tensors for storing)."""

    variant: str
    moments: Moments
    hyper: dict[str, Any]
    curve: list[dict[str, float]]
    candidates: list[dict[str, Any]] = field(default_factory=list)
    state: dict[str, torch.Tensor] = field(default_factory=dict)


#: the learning curve's validation score each epoch: this many MC passes on at most VALIDATION_SAMPLES
#: evenly spaced validation samples (the final choice between candidates uses the same)
VALIDATION_PASSES, VALIDATION_SAMPLES = 10, 2000


def _checked_subset(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    if len(x) <= VALIDATION_SAMPLES:
        return x, y
    idx = torch.linspace(0, len(x) - 1, VALIDATION_SAMPLES).long()
    return x[idx], y[idx]


def _batches(n: int, size: int, generator: torch.Generator):
    order = torch.randperm(n, generator=generator)
    for s in range(0, n, size):
        yield order[s : s + size]


def _dropout_moments(net: DropoutNet, passes: int, seed: int) -> Moments:
    def moments(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        g = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            outs = [net(x.float(), g) for _ in range(passes)]
        return _combine(torch.stack([m for m, _ in outs]), torch.stack([s for _, s in outs]))

    return moments


def _fit_dropout(x, y, xv, yv, hidden, p, length_scale, epochs, batch, lr, seed, passes, progress):
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    net = DropoutNet(x, y, hidden, p)
    decay = length_scale**2 * (1.0 - p) / (2.0 * len(x))
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=decay)
    curve = []
    for epoch in range(epochs):
        total = 0.0
        for idx in _batches(len(x), batch, g):
            mean, std = net(x[idx], g)
            loss = -gaussian_log_lik(y[idx], mean, std).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        xc, yc = _checked_subset(xv, yv)
        val = float(gaussian_log_lik(yc, *_dropout_moments(net, VALIDATION_PASSES, seed)(xc)).mean())
        curve.append({"epoch": epoch + 1, "train_nll": total / len(x), "val_log_lik": val})
        if progress is not None:
            progress(curve[-1])
    return net, curve


def _fit_pyro(x, y, xv, yv, hidden, prior_scale, epochs, batch, lr, seed, passes, progress):
    import pyro
    import pyro.distributions as dist
    from pyro.infer import SVI, Predictive, Trace_ELBO
    from pyro.infer.autoguide import AutoNormal
    from pyro.nn import PyroModule, PyroSample

    pyro.clear_param_store()
    pyro.set_rng_seed(seed)
    standard = _Standard(x, y - x)
    n_total, d_out = len(x), y.shape[1]

    class Net(PyroModule):
        def __init__(self):
            super().__init__()
            dims = [x.shape[1], *hidden, 2 * d_out]
            self.layers = PyroModule[nn.ModuleList]([PyroModule[nn.Linear](a, b) for a, b in zip(dims[:-1], dims[1:], strict=False)])
            for layer, (a, b) in zip(self.layers, zip(dims[:-1], dims[1:], strict=False), strict=False):
                layer.weight = PyroSample(dist.Normal(0.0, prior_scale).expand([b, a]).to_event(2))
                layer.bias = PyroSample(dist.Normal(0.0, prior_scale).expand([b]).to_event(1))

        def forward(self, xb, yb=None):
            h = (xb - standard.x_loc) / standard.x_scale
            for layer in self.layers[:-1]:
                h = torch.relu(layer(h))
            out = self.layers[-1](h)
            loc, scale = gaussian_head(out, xb + standard.r_loc, standard.r_scale)
            pyro.deterministic("loc", loc)
            pyro.deterministic("scale", scale)
            with pyro.plate("data", size=n_total, subsample=torch.arange(len(xb))):
                pyro.sample("y", dist.Normal(loc, scale).to_event(1), obs=yb)
            return loc

    model = Net()
    guide = AutoNormal(model, init_scale=0.01)
    svi = SVI(model, guide, pyro.optim.Adam({"lr": lr}), Trace_ELBO())
    g = torch.Generator().manual_seed(seed)
    curve = []

    def moments_of(n_passes: int) -> Moments:
        def moments(xq: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            pyro.set_rng_seed(seed)
            pred = Predictive(model, guide=guide, num_samples=n_passes, return_sites=("loc", "scale"))
            with torch.no_grad():
                got = pred(xq.float())
            return _combine(got["loc"].reshape(n_passes, len(xq), d_out), got["scale"].reshape(n_passes, len(xq), d_out))

        return moments

    for epoch in range(epochs):
        total = 0.0
        for idx in _batches(len(x), batch, g):
            total += svi.step(x[idx], y[idx])
        xc, yc = _checked_subset(xv, yv)
        val = float(gaussian_log_lik(yc, *moments_of(VALIDATION_PASSES)(xc)).mean())
        curve.append({"epoch": epoch + 1, "train_nll": total / len(x), "val_log_lik": val})
        if progress is not None:
            progress(curve[-1])
    state = {k: v.detach().clone() for k, v in pyro.get_param_store().items()}
    return moments_of(passes), curve, state


def fit(x: torch.Tensor, y: torch.Tensor, x_val: torch.Tensor, y_val: torch.Tensor, variant: str = "dropout", *,
        hidden: Sequence[int] = (256, 256), epochs: int = 40, batch: int = 512, lr: float = 1e-3, seed: int = 0,
        passes: int = 100, rates: Sequence[float] = (0.05, 0.1, 0.2), length_scales: Sequence[float] = (1e-2,),
        prior_scales: Sequence[float] = (1.0,), progress: Callable[[dict[str, float]], None] | None = None) -> FitResult:
    """Fit ``p(y | x)`` on ``(x, y)`` ``[N, D]``; the hyperparameters (dropout rate and length scale,
    or the prior scale for ``"pyro"``) are chosen by the validation log-likelihood on
    ``(x_val, y_val)``. ``passes`` MC passes give the predictive moments."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    for name, (a, b) in {"training": (x, y), "validation": (x_val, y_val)}.items():
        if a.dim() != 2 or b.shape != a.shape or len(a) < 2:
            raise ValueError(f"the {name} data must be two [N, D] arrays of the same shape with N >= 2, "
                             f"got {list(a.shape)} and {list(b.shape)}")
        if not (torch.isfinite(a).all() and torch.isfinite(b).all()):
            raise ValueError(f"the {name} data hold non-finite values")
    x, y, x_val, y_val = (t.float() for t in (x, y, x_val, y_val))
    candidates, best = [], None
    if variant == "dropout":
        for p in rates:
            for ls in length_scales:
                net, curve = _fit_dropout(x, y, x_val, y_val, hidden, p, ls, epochs, batch, lr, seed, passes, progress)
                val = curve[-1]["val_log_lik"]
                candidates.append({"dropout": p, "length_scale": ls, "val_log_lik": val})
                if best is None or val > best[0]:
                    best = (val, net, curve, {"dropout": p, "length_scale": ls})
        _, net, curve, hyper = best  # type: ignore[misc]
        net.eval()
        return FitResult(variant, _dropout_moments(net, passes, seed), {**hyper, "hidden": list(hidden), "passes": passes},
                         curve, candidates, {k: v.detach().clone() for k, v in net.state_dict().items()})
    for ps in prior_scales:
        moments, curve, state = _fit_pyro(x, y, x_val, y_val, hidden, ps, epochs, batch, lr, seed, passes, progress)
        val = curve[-1]["val_log_lik"]
        candidates.append({"prior_scale": ps, "val_log_lik": val})
        if best is None or val > best[0]:
            best = (val, moments, curve, {"prior_scale": ps}, state)
    _, moments, curve, hyper, state = best  # type: ignore[misc]
    return FitResult(variant, moments, {**hyper, "hidden": list(hidden), "passes": passes}, curve, candidates, state)


def score(moments: Moments, x: torch.Tensor, y: torch.Tensor) -> dict[str, float]:
    """Held-out scores of a density given by its ``moments``: mean log-likelihood per sample and the
    fraction of components inside their central 95 % predictive interval."""
    mean, std = moments(x.float())
    z = ((y.float() - mean) / std).abs()
    return {"log_lik": float(gaussian_log_lik(y.float(), mean, std).mean()), "coverage_95": float((z <= 1.959964).float().mean()),
            "samples": len(x)}


def coverage_curve(moments: Moments, x: torch.Tensor, y: torch.Tensor,
                   levels: Sequence[float] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)) -> list[tuple[float, float]]:
    """(nominal level, observed coverage) of the central predictive intervals: the calibration plot."""
    mean, std = moments(x.float())
    z = ((y.float() - mean) / std).abs()
    normal = torch.distributions.Normal(0.0, 1.0)
    out = []
    for lv in levels:
        half = float(normal.icdf(torch.tensor(0.5 + lv / 2)))
        out.append((float(lv), float((z <= half).float().mean())))
    return out
