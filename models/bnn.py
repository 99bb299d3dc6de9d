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

``head="bernoulli"`` fits a probability instead, ``p(y = 1 | x) = sigmoid(f(x))`` for labels
``y`` in {0, 1} (the learned object-link stimulus's contact probability, :mod:`models.learned`),
by the same two recipes; its "moments" are the predictive probability ``E[sigmoid(f)]`` over
the passes and the passes' std of it.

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

__all__ = ["DropoutNet", "FitResult", "fit", "score", "coverage_curve", "VARIANTS", "HEADS", "gaussian_log_lik", "gaussian_head",
           "mc_dropout", "bernoulli_log_lik", "bernoulli_score", "reliability_curve", "predictive_log_lik"]

VARIANTS = ("dropout", "pyro")
#: the likelihoods a network can end in: a heteroscedastic Gaussian on ``y - x``, or a probability of ``y = 1``
HEADS = ("gaussian", "bernoulli")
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


def bernoulli_log_lik(y: torch.Tensor, prob: torch.Tensor, floor: float = 1e-6) -> torch.Tensor:
    """Per-sample ``log p(y)`` of labels ``y`` in {0, 1} under probabilities ``prob`` (clamped to
    ``[floor, 1 - floor]``), summed over the last axis."""
    p = prob.clamp(floor, 1.0 - floor)
    return (y * torch.log(p) + (1.0 - y) * torch.log1p(-p)).sum(-1)


def predictive_log_lik(y: torch.Tensor, moments: tuple[torch.Tensor, torch.Tensor], head: str = "gaussian") -> torch.Tensor:
    """Per-sample predictive log-likelihood of ``y`` under a density's ``moments`` (mean and std, or
    for ``head="bernoulli"`` the probability and its std over the passes)."""
    return bernoulli_log_lik(y, moments[0]) if head == "bernoulli" else gaussian_log_lik(y, *moments)


def _head_out(out: torch.Tensor, x: torch.Tensor, standard: _Standard, head: str) -> tuple[torch.Tensor, ...]:
    """A network's raw output -> its likelihood's parameters: (mean, std), or (logit,)."""
    if head == "bernoulli":
        return (out,)
    return gaussian_head(out, x + standard.r_loc, standard.r_scale)


def _train_log_lik(y: torch.Tensor, params: tuple[torch.Tensor, ...], head: str) -> torch.Tensor:
    if head == "bernoulli":
        return -torch.nn.functional.binary_cross_entropy_with_logits(params[0], y, reduction="none").sum(-1)
    return gaussian_log_lik(y, *params)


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

    def __init__(self, x: torch.Tensor, y: torch.Tensor, hidden: Sequence[int], p: float, head: str = "gaussian"):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"the dropout rate must be in [0, 1), got {p}")
        self.p, self.likelihood = float(p), head
        self.standard = _Standard(x, y - x if head == "gaussian" else torch.zeros_like(y))
        dims = [x.shape[1], *hidden]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:], strict=False))
        self.head = nn.Linear(dims[-1], (2 if head == "gaussian" else 1) * y.shape[1])

    def _drop(self, h: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        return mc_dropout(h, self.p, generator)

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, ...]:
        s = self.standard
        h = self._drop((x - s.x_loc) / s.x_scale, generator)
        for layer in self.layers:
            h = self._drop(torch.relu(layer(h)), generator)
        return _head_out(self.head(h), x, s, self.likelihood)


def _combine(means: torch.Tensor, stds: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Passes ``[T, P, D]`` -> predictive mean and std ``[P, D]`` (``E[s^2] + Var[mu]``)."""
    mean = means.mean(0)
    var = (stds * stds).mean(0) + means.var(0, unbiased=False)
    return mean, var.sqrt()


def _combine_passes(passes: list[tuple[torch.Tensor, ...]], head: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The passes' likelihood parameters -> the predictive moments (:func:`_combine`; for a
    Bernoulli head the mean probability and the passes' std of it)."""
    if head == "bernoulli":
        probs = torch.sigmoid(torch.stack([p[0] for p in passes]))
        return probs.mean(0), probs.std(0, unbiased=False)
    return _combine(torch.stack([m for m, _ in passes]), torch.stack([s for _, s in passes]))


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
        return _combine_passes(outs, net.likelihood)

    return moments


def _fit_dropout(x, y, xv, yv, hidden, p, length_scale, epochs, batch, lr, seed, passes, progress, head="gaussian"):
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    net = DropoutNet(x, y, hidden, p, head)
    decay = length_scale**2 * (1.0 - p) / (2.0 * len(x))
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=decay)
    curve = []
    for epoch in range(epochs):
        total = 0.0
        for idx in _batches(len(x), batch, g):
            loss = -_train_log_lik(y[idx], net(x[idx], g), head).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        xc, yc = _checked_subset(xv, yv)
        val = float(predictive_log_lik(yc, _dropout_moments(net, VALIDATION_PASSES, seed)(xc), head).mean())
        curve.append({"epoch": epoch + 1, "train_nll": total / len(x), "val_log_lik": val})
        if progress is not None:
            progress(curve[-1])
    return net, curve


def _fit_pyro(x, y, xv, yv, hidden, prior_scale, epochs, batch, lr, seed, passes, progress, head="gaussian"):
    import pyro
    import pyro.distributions as dist
    from pyro.infer import SVI, Predictive, Trace_ELBO
    from pyro.infer.autoguide import AutoNormal
    from pyro.nn import PyroModule, PyroSample

    pyro.clear_param_store()
    pyro.set_rng_seed(seed)
    standard = _Standard(x, y - x if head == "gaussian" else torch.zeros_like(y))
    n_total, d_out = len(x), y.shape[1]
    sites = ("loc", "scale") if head == "gaussian" else ("logit",)

    class Net(PyroModule):
        def __init__(self):
            super().__init__()
            dims = [x.shape[1], *hidden, (2 if head == "gaussian" else 1) * d_out]
            self.layers = PyroModule[nn.ModuleList]([PyroModule[nn.Linear](a, b) for a, b in zip(dims[:-1], dims[1:], strict=False)])
            for layer, (a, b) in zip(self.layers, zip(dims[:-1], dims[1:], strict=False), strict=False):
                layer.weight = PyroSample(dist.Normal(0.0, prior_scale).expand([b, a]).to_event(2))
                layer.bias = PyroSample(dist.Normal(0.0, prior_scale).expand([b]).to_event(1))

        def forward(self, xb, yb=None):
            h = (xb - standard.x_loc) / standard.x_scale
            for layer in self.layers[:-1]:
                h = torch.relu(layer(h))
            params = _head_out(self.layers[-1](h), xb, standard, head)
            for site, value in zip(sites, params, strict=True):
                pyro.deterministic(site, value)
            like = dist.Normal(*params) if head == "gaussian" else dist.Bernoulli(logits=params[0])
            with pyro.plate("data", size=n_total, subsample=torch.arange(len(xb))):
                pyro.sample("y", like.to_event(1), obs=yb)
            return params[0]

    model = Net()
    guide = AutoNormal(model, init_scale=0.01)
    svi = SVI(model, guide, pyro.optim.Adam({"lr": lr}), Trace_ELBO())
    g = torch.Generator().manual_seed(seed)
    curve = []

    def moments_of(n_passes: int) -> Moments:
        def moments(xq: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            pyro.set_rng_seed(seed)
            pred = Predictive(model, guide=guide, num_samples=n_passes, return_sites=sites)
            with torch.no_grad():
                got = pred(xq.float())
            per_pass = [got[site].reshape(n_passes, len(xq), d_out) for site in sites]
            return _combine_passes(list(zip(*per_pass, strict=True)), head)

        return moments

    for epoch in range(epochs):
        total = 0.0
        for idx in _batches(len(x), batch, g):
            total += svi.step(x[idx], y[idx])
        xc, yc = _checked_subset(xv, yv)
        val = float(predictive_log_lik(yc, moments_of(VALIDATION_PASSES)(xc), head).mean())
        curve.append({"epoch": epoch + 1, "train_nll": total / len(x), "val_log_lik": val})
        if progress is not None:
            progress(curve[-1])
    state = {k: v.detach().clone() for k, v in pyro.get_param_store().items()}
    return moments_of(passes), curve, state


def fit(x: torch.Tensor, y: torch.Tensor, x_val: torch.Tensor, y_val: torch.Tensor, variant: str = "dropout", *,
        hidden: Sequence[int] = (256, 256), epochs: int = 40, batch: int = 512, lr: float = 1e-3, seed: int = 0,
        passes: int = 100, rates: Sequence[float] = (0.05, 0.1, 0.2), length_scales: Sequence[float] = (1e-2,),
        prior_scales: Sequence[float] = (1.0,), progress: Callable[[dict[str, float]], None] | None = None,
        head: str = "gaussian") -> FitResult:
    """Fit ``p(y | x)`` on ``(x, y)`` ``[N, D]``; the hyperparameters (dropout rate and length scale,
    or the prior scale for ``"pyro"``) are chosen by the validation log-likelihood on
    ``(x_val, y_val)``. ``passes`` MC passes give the predictive moments. ``head="bernoulli"``:
    ``y`` ``[N, 1]`` labels in {0, 1}, the probability of 1 (any number of inputs)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    if head not in HEADS:
        raise ValueError(f"head must be one of {', '.join(HEADS)}, got {head!r}")
    for name, (a, b) in {"training": (x, y), "validation": (x_val, y_val)}.items():
        same = b.shape == a.shape if head == "gaussian" else (b.dim() == 2 and len(b) == len(a))
        if a.dim() != 2 or not same or len(a) < 2:
            raise ValueError(f"the {name} data must be two [N, D] arrays of the same shape with N >= 2, "
                             f"got {list(a.shape)} and {list(b.shape)}" if head == "gaussian" else
                             f"the {name} data must be inputs [N, D] and labels [N, K] with N >= 2, "
                             f"got {list(a.shape)} and {list(b.shape)}")
        if not (torch.isfinite(a).all() and torch.isfinite(b).all()):
            raise ValueError(f"the {name} data hold non-finite values")
        if head == "bernoulli" and not ((b == 0) | (b == 1)).all():
            raise ValueError(f"the {name} labels of a Bernoulli head must be 0 or 1")
    x, y, x_val, y_val = (t.float() for t in (x, y, x_val, y_val))
    candidates, best = [], None
    if variant == "dropout":
        for p in rates:
            for ls in length_scales:
                net, curve = _fit_dropout(x, y, x_val, y_val, hidden, p, ls, epochs, batch, lr, seed, passes, progress, head)
                val = curve[-1]["val_log_lik"]
                candidates.append({"dropout": p, "length_scale": ls, "val_log_lik": val})
                if best is None or val > best[0]:
                    best = (val, net, curve, {"dropout": p, "length_scale": ls})
        _, net, curve, hyper = best  # type: ignore[misc]
        net.eval()
        return FitResult(variant, _dropout_moments(net, passes, seed), {**hyper, "hidden": list(hidden), "passes": passes},
                         curve, candidates, {k: v.detach().clone() for k, v in net.state_dict().items()})
    for ps in prior_scales:
        moments, curve, state = _fit_pyro(x, y, x_val, y_val, hidden, ps, epochs, batch, lr, seed, passes, progress, head)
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


def bernoulli_score(prob: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, y: torch.Tensor) -> dict[str, float]:
    """Held-out scores of a probability model ``prob(x) -> [N, 1]``: the mean Bernoulli
    log-likelihood per sample, the Brier score and the observed and predicted rates of 1."""
    p = prob(x.float()).reshape(y.shape)
    yf = y.float()
    return {"log_lik": float(bernoulli_log_lik(yf, p).mean()), "brier": float(((p - yf) ** 2).mean()),
            "rate": float(yf.mean()), "predicted_rate": float(p.mean()), "samples": len(x)}


def reliability_curve(prob: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, y: torch.Tensor,
                      bins: Sequence[float] = (0.0, 0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 1.0)) -> list[tuple[float, float, int]]:
    """(mean predicted probability, observed rate, samples) per bin of predicted probability: the
    calibration plot of a probability model (empty bins left out)."""
    p = prob(x.float()).reshape(-1)
    yf = y.float().reshape(-1)
    out = []
    edges = list(bins)
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        m = (p >= lo) & ((p < hi) if i < len(edges) - 2 else (p <= hi))
        if int(m.sum()):
            out.append((float(p[m].mean()), float(yf[m].mean()), int(m.sum())))
    return out
