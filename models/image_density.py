"""The image observation model (Section 4.2.4): a convolutional BNN that reads the link shapes off
a sensor image, used as the filters' observation likelihood.

The thesis trains ``p(x | image)``: "the input uses camera images for the observation q with the
output of the corresponding state x; convolutional layers encode sensor images into features of
size 256, followed by two fully connected layers with 256 hidden units". Here:

- the image is the simulation's 128x128x3 LiDAR projection (or the camera's), uint8;
- :class:`ImageEncoder` (five stride-2 convolutions and a linear layer) gives the 256 features;
- two fully connected ReLU layers and a heteroscedastic Gaussian head give
  ``N(x; mu(image), diag s(image)^2)`` over the shape ``x`` ``[J, 2]`` (amplitude, offset per joint);
- the uncertainty lives in the fully connected part, in one of two forms (:func:`models.bnn`'s
  variants): MC dropout on the features and the hidden layers (Gal and Ghahramani), or a Pyro
  BNN with Normal priors on those layers' weights and an ``AutoNormal`` guide (SVI); the encoder is
  a point estimate in both. Both become the same thing at evaluation: ``passes`` weight sets
  ``W_t = (loc + scale * eps_t) * m_t / (1 - p)`` (dropout: ``scale = 0``, masks ``m_t``; Pyro:
  ``p = 0``, draws ``eps_t``), drawn once from a seeded generator, so the same density file gives
  the same moments. The predictive moments are ``E[mu]`` and ``E[s^2] + Var[mu]`` over the sets.

A frame costs one encoder pass and ``passes`` batched head passes, not a network per particle; the
particles then need one Gaussian each (:class:`ImageObservation`). A frame whose features leave the
range the training images spanned (more than ``OUT_OF_RANGE_SHARE`` of them) is flagged in
``stats`` and contributes nothing, like a lost reading.

>>> torch.manual_seed(0) is not None
True
>>> enc = ImageEncoder(size=64, features=16)
>>> d = ImageGaussian.untrained(enc, joints=3, hidden=(8, 8), passes=4)
>>> mean, std = d.moments(torch.zeros(64, 64, 3, dtype=torch.uint8))
>>> tuple(mean.shape), bool((std > 0).all())
((3, 2), True)
"""

from __future__ import annotations

import io
import json
import pickle
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from models.bnn import gaussian_head, mc_dropout
from models.densities import normal_log_prob, register_parameter_set
from models.parameters import ParameterSet, param

__all__ = ["ImageEncoder", "ImageGaussian", "ImageObservation", "fit_image", "save_image_density", "load_image_density",
           "IMAGE_KIND", "OUT_OF_RANGE_SHARE", "image_score"]

IMAGE_KIND = "image-observation"
#: a frame counts as outside the training range when more than this share of its features lie
#: outside the range (min to max) the training images' features spanned
OUT_OF_RANGE_SHARE = 0.1
_FILE, _MANIFEST = "image-model.pt", "manifest.json"


class ImageEncoder(nn.Module):
    """uint8 images ``[B, H, W, 3]`` -> ``features`` ReLU features: a 5x5 then four 3x3 stride-2
    convolutions (``channels``) and a linear layer. ``size`` (H = W) must be a multiple of 32."""

    def __init__(self, size: int = 128, features: int = 256, channels: Sequence[int] = (16, 32, 32, 32, 32)):
        super().__init__()
        if size % 32 or size < 32:
            raise ValueError(f"the image size must be a positive multiple of 32, got {size}")
        self.size, self.features = int(size), int(features)
        chans = [3, *channels]
        convs = [nn.Conv2d(chans[0], chans[1], 5, stride=2, padding=2)]
        convs += [nn.Conv2d(a, b, 3, stride=2, padding=1) for a, b in zip(chans[1:-1], chans[2:], strict=False)]
        self.convs = nn.ModuleList(convs)
        side = size // 2 ** len(convs)
        self.linear = nn.Linear(chans[-1] * side * side, features)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.shape[-3:] != (self.size, self.size, 3):
            raise ValueError(f"the image model reads [{self.size}, {self.size}, 3] images, got {list(images.shape)}")
        h = images.reshape(-1, self.size, self.size, 3).permute(0, 3, 1, 2).float() / 255.0
        for conv in self.convs:
            h = torch.relu(conv(h))
        return torch.relu(self.linear(h.flatten(1)))


def _head(x: torch.Tensor, weights: Sequence[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    """Features ``[T, B, F]`` through the fully connected layers, weights ``[T, out, in]`` and biases
    ``[T, out]``, ReLU between them."""
    h = x
    for i, (w, b) in enumerate(weights):
        h = torch.baddbmm(b[:, None, :], h, w.transpose(1, 2))
        if i < len(weights) - 1:
            h = torch.relu(h)
    return h


@dataclass(eq=False)
class ImageGaussian:
    """A trained ``p(x | image)``: the ``encoder``, the fully connected layers' weight
    distribution per layer (``layers``: dicts of ``weight_loc``, ``weight_scale``, ``bias_loc``,
    ``bias_scale``), the dropout rate ``p`` on each layer's input, the target standardisation
    ``r_loc``/``r_scale`` ``[2J]``, the training features' range ``feature_low``/``feature_high``,
    and ``passes`` weight sets drawn from ``seed``. ``stats`` counts frames and flagged ones."""

    encoder: ImageEncoder
    layers: list[dict[str, torch.Tensor]]
    p: float
    r_loc: torch.Tensor
    r_scale: torch.Tensor
    feature_low: torch.Tensor
    feature_high: torch.Tensor
    passes: int = 30
    seed: int = 0
    manifest: Mapping[str, Any] = field(default_factory=dict)
    stats: dict[str, int] = field(default_factory=lambda: {"evaluations": 0, "out_of_range": 0})

    kind = IMAGE_KIND

    def __post_init__(self) -> None:
        if not 0.0 <= self.p < 1.0:
            raise ValueError(f"the dropout rate must be in [0, 1), got {self.p}")
        if self.passes < 1:
            raise ValueError(f"passes must be at least 1, got {self.passes}")
        self.encoder.eval()
        g = torch.Generator().manual_seed(int(self.seed))
        sets = []
        for layer in self.layers:
            w_loc, w_scale, b_loc, b_scale = (layer[k].float() for k in ("weight_loc", "weight_scale", "bias_loc", "bias_scale"))
            T = self.passes
            w = w_loc + w_scale * torch.randn((T, *w_loc.shape), generator=g)
            b = b_loc + b_scale * torch.randn((T, *b_loc.shape), generator=g)
            if self.p > 0:
                keep = torch.bernoulli(torch.full((T, 1, w_loc.shape[1]), 1.0 - self.p), generator=g)
                w = w * keep / (1.0 - self.p)
            sets.append((w.contiguous(), b.contiguous()))
        self._sets = sets

    @property
    def name(self) -> str:
        return str(self.manifest.get("name", self.kind))

    @property
    def joints(self) -> int:
        return int(self.r_loc.numel()) // 2

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return (self.encoder.size, self.encoder.size, 3)

    @classmethod
    def untrained(cls, encoder: ImageEncoder, joints: int, hidden: Sequence[int] = (256, 256), passes: int = 30,
                  p: float = 0.1) -> ImageGaussian:
        """A density with freshly initialised layers (for tests and shapes; not for filtering)."""
        dims = [encoder.features, *hidden, 4 * joints]
        layers = []
        for a, b in zip(dims[:-1], dims[1:], strict=False):
            lin = nn.Linear(a, b)
            layers.append({"weight_loc": lin.weight.detach(), "weight_scale": torch.zeros(b, a),
                           "bias_loc": lin.bias.detach(), "bias_scale": torch.zeros(b)})
        big = torch.full((encoder.features,), 1e9)
        return cls(encoder, layers, p, torch.zeros(2 * joints), torch.ones(2 * joints), -big, big, passes)

    def features(self, images: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.encoder(images)

    def moments_of_features(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Features ``[B, F]`` -> the shape's predictive mean and std ``[B, J, 2]``."""
        with torch.no_grad():
            out = _head(feats[None].expand(self.passes, -1, -1), self._sets)  # [T, B, 4J]
            means, stds = gaussian_head(out, self.r_loc, self.r_scale)
            mean = means.mean(0)
            var = (stds * stds).mean(0) + means.var(0, unbiased=False)
        return mean.reshape(-1, self.joints, 2), var.sqrt().reshape(-1, self.joints, 2)

    def outside(self, feats: torch.Tensor) -> torch.Tensor:
        """Per frame ``[B]``: whether more than ``OUT_OF_RANGE_SHARE`` of its features leave the training range."""
        out = (feats < self.feature_low) | (feats > self.feature_high)
        return out.float().mean(-1) > OUT_OF_RANGE_SHARE

    def moments(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One frame ``[H, W, 3]`` -> mean and std of the shape ``[J, 2]``."""
        mean, std = self.moments_of_features(self.features(image[None]))
        return mean[0], std[0]

    def frame(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The frame's moments, or None (counted in ``stats``) when it lies outside the training range."""
        feats = self.features(torch.as_tensor(image)[None])
        self.stats["evaluations"] += 1
        if bool(self.outside(feats)[0]):
            self.stats["out_of_range"] += 1
            return None
        mean, std = self.moments_of_features(feats)
        return mean[0], std[0]

    def out_of_range_fraction(self) -> float:
        n = self.stats["evaluations"]
        return self.stats["out_of_range"] / n if n else 0.0


@dataclass(frozen=True)
class ImageObservation(ParameterSet):
    """The observation likelihood from an image model: ``log N(x^l; mu^l(Q), s^l(Q)^2)`` per link,
    times ``observation_weight``, the image ``Q`` ``[H, W, 3]`` decoded once per call (a filter step calls it once). Particles
    ``[N, L, D]`` -> ``[N]`` (``event_dims=1``: ``[N, L]``); DisBC's per-link form
    :meth:`link_log_prob` takes ``[L, N, D]``. A flagged frame contributes zeros."""

    density: Any = field(default=None, metadata={"numeric": False})
    observation_weight: float = param(1.0, "1", "exponent on the likelihood, a tempering (1: the model as fitted)", low=0.0,
                                      inclusive=True)
    label = "(4.2.4), image model"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.density, ImageGaussian):
            raise ValueError(f"ImageObservation takes a models.image_density.ImageGaussian, got {self.density!r}")

    @property
    def observation_shape(self) -> tuple[int, int, int]:
        return self.density.image_shape

    def log_prob(self, q: torch.Tensor, x: torch.Tensor, event_dims: int = 2) -> torch.Tensor:
        lp = self.link_log_prob(q, x.transpose(0, 1)).transpose(0, 1)  # [N, L]
        return lp.sum(-1) if event_dims == 2 else lp

    def link_log_prob(self, q: torch.Tensor, x: torch.Tensor, links: torch.Tensor | None = None) -> torch.Tensor:
        """DisBC's form: particles ``[L, N, D]`` -> ``[L, N]``; ``links`` (indices into the decoded
        links, default all) when ``x`` holds some of them only (a worker hosting a group of links)."""
        idx = torch.arange(self.density.joints) if links is None else links.cpu()
        if x.dim() != 3 or x.shape[0] != len(idx) or x.shape[-1] != 2:
            raise ValueError(f"the image model {self.density.name} decodes {self.density.joints} links of 2 numbers; "
                             f"the particles are {list(x.shape)} for links {idx.tolist()}")
        got = self.density.frame(q)
        if got is None:
            return torch.zeros(x.shape[:2], dtype=x.dtype, device=x.device)
        mean, std = (t[idx].to(x.device, x.dtype) for t in got)
        return self.observation_weight * normal_log_prob(x, mean[:, None, :], std[:, None, :]).sum(-1)


register_parameter_set(ImageObservation)


# ---------------------------------------------------------------- training


class _DropoutImageNet(nn.Module):
    def __init__(self, encoder: ImageEncoder, out_dim: int, hidden: Sequence[int], p: float):
        super().__init__()
        self.encoder, self.p = encoder, float(p)
        dims = [encoder.features, *hidden, 2 * out_dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:], strict=False))

    def forward(self, images: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        h = self.encoder(images)
        for i, layer in enumerate(self.layers):
            h = layer(mc_dropout(h, self.p, generator))
            if i < len(self.layers) - 1:
                h = torch.relu(h)
        return h


@dataclass
class ImageFitResult:
    density: ImageGaussian
    curve: list[dict[str, float]]
    hyper: dict[str, Any]


def _standard(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    flat = x.reshape(len(x), -1)
    return flat.mean(0), flat.std(0).clamp_min(1e-6)


def _feature_range(encoder: ImageEncoder, images: torch.Tensor, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.no_grad():
        f = torch.cat([encoder(images[s : s + batch]) for s in range(0, len(images), batch)])
    return f.min(0).values, f.max(0).values


def image_score(density: ImageGaussian, images: torch.Tensor, x: torch.Tensor, batch: int = 256) -> dict[str, float]:
    """Held-out scores: mean log-likelihood per joint sample (two numbers, as the other densities
    count them), the 95 % interval coverage, and the share of frames flagged as out of range."""
    lls, zs, flagged = [], [], 0
    for s in range(0, len(images), batch):
        feats = density.features(images[s : s + batch])
        flagged += int(density.outside(feats).sum())
        mean, std = density.moments_of_features(feats)
        xs = x[s : s + batch].float()
        lls.append(normal_log_prob(xs, mean, std).sum(-1).reshape(-1))
        zs.append(((xs - mean) / std).abs().reshape(-1))
    ll, z = torch.cat(lls), torch.cat(zs)
    return {"log_lik": float(ll.mean()), "coverage_95": float((z <= 1.959964).float().mean()), "samples": int(ll.numel()),
            "frames": len(images), "out_of_range_frames": flagged / max(len(images), 1)}


def fit_image(images: torch.Tensor, x: torch.Tensor, images_val: torch.Tensor, x_val: torch.Tensor, variant: str = "dropout", *,
              hidden: Sequence[int] = (256, 256), features: int = 256, channels: Sequence[int] = (16, 32, 32, 32, 32),
              epochs: int = 15, batch: int = 64, lr: float = 1e-3,
              seed: int = 0, passes: int = 30, rate: float = 0.1, length_scale: float = 1e-2, prior_scale: float = 1.0,
              progress: Callable[[dict[str, float]], None] | None = None) -> ImageFitResult:
    """Fit ``p(x | image)`` on uint8 ``images`` ``[N, H, W, 3]`` and shapes ``x`` ``[N, J, 2]``:
    ``variant="dropout"`` (rate ``rate``, weight decay ``l^2 (1 - p) / (2 N)``) or ``"pyro"``
    (priors ``N(0, prior_scale)`` on the fully connected weights, SVI). The learning curve's
    validation score is :func:`image_score` on ``(images_val, x_val)`` each epoch."""
    if variant not in ("dropout", "pyro"):
        raise ValueError(f"variant must be 'dropout' or 'pyro', got {variant!r}")
    for name, (im, xs) in {"training": (images, x), "validation": (images_val, x_val)}.items():
        if im.dim() != 4 or im.shape[-1] != 3 or im.dtype != torch.uint8:
            raise ValueError(f"the {name} images must be uint8 [N, H, W, 3], got {im.dtype} {list(im.shape)}")
        if xs.dim() != 3 or xs.shape[-1] != 2 or len(xs) != len(im) or len(im) < 2:
            raise ValueError(f"the {name} shapes must be [N, J, 2] with one per image (N >= 2), got {list(xs.shape)} "
                             f"for {len(im)} images")
        if not torch.isfinite(xs).all():
            raise ValueError(f"the {name} shapes hold non-finite values")
    if images.shape[1] != images.shape[2]:
        raise ValueError(f"the image model reads square images, got {list(images.shape[1:])}")
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    joints = x.shape[1]
    loc, scale = _standard(x.float())
    target = ((x.float().reshape(len(x), -1) - loc) / scale)
    encoder = ImageEncoder(images.shape[1], features, channels)
    curve: list[dict[str, float]] = []
    n = len(images)

    def batches():
        order = torch.randperm(n, generator=g)
        for s in range(0, n, batch):
            yield order[s : s + batch]

    def nll(out: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        mean, std = gaussian_head(out, torch.zeros_like(loc), torch.ones_like(scale))
        return -normal_log_prob(target[idx], mean, std).sum(-1).mean()

    if variant == "dropout":
        net = _DropoutImageNet(encoder, 2 * joints, hidden, rate)
        decay = length_scale**2 * (1.0 - rate) / (2.0 * n)
        opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=decay)

        def density() -> ImageGaussian:
            layers = [{"weight_loc": lin.weight.detach().clone(), "weight_scale": torch.zeros_like(lin.weight),
                       "bias_loc": lin.bias.detach().clone(), "bias_scale": torch.zeros_like(lin.bias)} for lin in net.layers]
            return ImageGaussian(encoder, layers, rate, loc, scale, *_feature_range(encoder, images, 256), passes, seed)

        for epoch in range(epochs):
            net.train()
            total = 0.0
            for idx in batches():
                loss = nll(net(images[idx], g), idx)
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            d = density()
            encoder.train(False)
            curve.append({"epoch": epoch + 1, "train_nll": total / n, "val_log_lik": image_score(d, images_val, x_val)["log_lik"]})
            if progress is not None:
                progress(curve[-1])
        return ImageFitResult(density(), curve, {"dropout": rate, "length_scale": length_scale, "hidden": list(hidden),
                                                  "features": features, "channels": list(channels), "passes": passes})

    import pyro
    import pyro.distributions as dist
    from pyro.infer import SVI, Trace_ELBO
    from pyro.infer.autoguide import AutoNormal
    from pyro.nn import PyroModule, PyroSample

    pyro.clear_param_store()
    pyro.set_rng_seed(seed)
    dims = [features, *hidden, 4 * joints]

    class Net(PyroModule):
        def __init__(self):
            super().__init__()
            self.layers = PyroModule[nn.ModuleList]([PyroModule[nn.Linear](a, b) for a, b in zip(dims[:-1], dims[1:], strict=False)])
            for layer, (a, b) in zip(self.layers, zip(dims[:-1], dims[1:], strict=False), strict=False):
                layer.weight = PyroSample(dist.Normal(0.0, prior_scale).expand([b, a]).to_event(2))
                layer.bias = PyroSample(dist.Normal(0.0, prior_scale).expand([b]).to_event(1))

        def forward(self, im, idx=None):
            h = pyro.module("encoder", encoder)(im)
            for i, layer in enumerate(self.layers):
                h = layer(h)
                if i < len(self.layers) - 1:
                    h = torch.relu(h)
            mean, std = gaussian_head(h, torch.zeros_like(loc), torch.ones_like(scale))
            with pyro.plate("data", size=n, subsample=torch.arange(len(im))):
                pyro.sample("x", dist.Normal(mean, std).to_event(1), obs=None if idx is None else target[idx])
            return mean

    model = Net()
    guide = AutoNormal(model, init_scale=0.01)
    svi = SVI(model, guide, pyro.optim.Adam({"lr": lr}), Trace_ELBO())

    def density() -> ImageGaussian:
        store = pyro.get_param_store()
        layers = []
        for i in range(len(dims) - 1):
            got = {}
            for part in ("weight", "bias"):
                got[f"{part}_loc"] = store[f"AutoNormal.locs.layers.{i}.{part}"].detach().clone()
                got[f"{part}_scale"] = store[f"AutoNormal.scales.layers.{i}.{part}"].detach().clone()
            layers.append(got)
        return ImageGaussian(encoder, layers, 0.0, loc, scale, *_feature_range(encoder, images, 256), passes, seed)

    for epoch in range(epochs):
        total = 0.0
        for idx in batches():
            total += svi.step(images[idx], idx)
        curve.append({"epoch": epoch + 1, "train_nll": total / n, "val_log_lik": image_score(density(), images_val, x_val)["log_lik"]})
        if progress is not None:
            progress(curve[-1])
    return ImageFitResult(density(), curve, {"prior_scale": prior_scale, "hidden": list(hidden), "features": features,
                                             "channels": list(channels), "passes": passes})


# ---------------------------------------------------------------- storage


def save_image_density(folder: str | Path, density: ImageGaussian, write: Callable[[Path, bytes], Any] | None = None,
                       extra: Mapping[str, bytes] | None = None) -> Path:
    """Write ``density`` to ``folder``: ``image-model.pt`` (tensors only) and ``manifest.json`` last."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write = write or (lambda p, b: Path(p).write_bytes(b))
    tensors = {f"encoder.{k}": v for k, v in density.encoder.state_dict().items()}
    for i, layer in enumerate(density.layers):  # an all-zero scale (the dropout variant's) is left out: zeros on loading
        tensors.update({f"layers.{i}.{k}": v for k, v in layer.items() if not (k.endswith("_scale") and not bool(v.any()))})
    tensors.update({"r_loc": density.r_loc, "r_scale": density.r_scale, "feature_low": density.feature_low,
                    "feature_high": density.feature_high})
    buf = io.BytesIO()
    torch.save(tensors, buf)
    write(folder / _FILE, buf.getvalue())
    for name, data in (extra or {}).items():
        write(folder / name, data)
    enc = density.encoder
    manifest = {**dict(density.manifest), "kind": IMAGE_KIND, "p": density.p, "passes": density.passes, "seed": density.seed,
                "layers": len(density.layers), "image_size": enc.size, "features": enc.features,
                "channels": [c.out_channels for c in enc.convs]}
    write(folder / _MANIFEST, (json.dumps(manifest, indent=2, default=float) + "\n").encode())
    return folder


def load_image_density(folder: str | Path) -> ImageGaussian:
    """Read a density :func:`save_image_density` wrote (tensors only: nothing is unpickled)."""
    from models.learned import DensityFileError

    folder = Path(folder)
    man, tab = folder / _MANIFEST, folder / _FILE
    if not man.is_file() or not tab.is_file():
        missing = [p.name for p in (man, tab) if not p.is_file()]
        raise DensityFileError(f"{folder} is not a complete image model: missing {', '.join(missing)}")
    try:
        m = json.loads(man.read_text())
        t = torch.load(tab, map_location="cpu", weights_only=True)
        enc = ImageEncoder(int(m["image_size"]), int(m["features"]), tuple(m["channels"]))
        enc.load_state_dict({k[len("encoder."):]: v for k, v in t.items() if k.startswith("encoder.")})
        layers = []
        for i in range(int(m["layers"])):
            w, b = t[f"layers.{i}.weight_loc"], t[f"layers.{i}.bias_loc"]
            layers.append({"weight_loc": w, "bias_loc": b, "weight_scale": t.get(f"layers.{i}.weight_scale", torch.zeros_like(w)),
                           "bias_scale": t.get(f"layers.{i}.bias_scale", torch.zeros_like(b))})
        return ImageGaussian(enc, layers, float(m["p"]), t["r_loc"], t["r_scale"], t["feature_low"], t["feature_high"],
                             int(m["passes"]), int(m["seed"]), m)
    except (ValueError, KeyError, TypeError, RuntimeError, pickle.UnpicklingError, EOFError) as err:
        raise DensityFileError(f"{folder}: not an image model the toolkit can read ({type(err).__name__}: {err})") from None


