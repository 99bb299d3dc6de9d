"""Fitting the image observation model (Section 4.2.4; :mod:`models.image_density`) on collected data.

:func:`fit_image_density` is what ``pgm-snake fit-density image-observation`` runs: the data's
sensor images (``pgm-snake collect --images lidar``) against the shape the robot executed, the
trials split as for the other kinds (:func:`pgm_snake.learned_densities.split_trials`), MC
dropout or the Pyro BNN. The folder gets ``image-model.pt`` (tensors only), ``curve.csv``,
``learning_curve.png``, ``calibration.png`` and ``manifest.json`` (last) with the held-out scores
of three densities of the executed shape on the same test samples:

- the image model, ``N(x; mu(image), s(image)^2)``;
- the analytic stand-in, the Gaussian observation ``N(x; q, sigma_o^2)`` around the shape fitted
  from the joint angles (Section 5.2.3; on the updates that have a fit);
- no image at all, the training shapes' own mean and spread, which says how much the image adds.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.bnn import coverage_curve, score
from models.densities import GaussianObservation
from models.image_density import IMAGE_KIND, fit_image, image_score, load_image_density, save_image_density
from pgm_snake.density_data import DataError, Pooled, image_pairs
from pgm_snake.files import write_bytes_atomic
from pgm_snake.runs import check_output_folder

__all__ = ["fit_image_density"]


def _split_arrays(trials: Mapping[Any, dict[str, np.ndarray]], idx: list[Any], image: str) -> dict[str, torch.Tensor]:
    ims, xs, qs = [], [], []
    for i in idx:
        im, x = image_pairs(trials[i], image)
        ok = np.isfinite(trials[i]["commanded"]).all(axis=(1, 2))
        ims.append(im)
        xs.append(x)
        qs.append(trials[i]["observed"][ok])
    return {"images": torch.as_tensor(np.concatenate(ims)), "x": torch.as_tensor(np.concatenate(xs), dtype=torch.float32),
            "q": torch.as_tensor(np.concatenate(qs), dtype=torch.float32)}


def _gaussian_score(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> dict[str, float]:
    """:func:`models.bnn.score` of fixed moments, per joint sample (two numbers)."""
    return score(lambda _: (mean.reshape(-1, 2), std.reshape(-1, 2)), x.reshape(-1, 2), x.reshape(-1, 2))


def _coverage(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> list[tuple[float, float]]:
    """:func:`models.bnn.coverage_curve` of fixed moments."""
    return coverage_curve(lambda _: (mean, std), x, x)


def fit_image_density(data: str | Path | Sequence[str | Path], out: str | Path, variant: str = "dropout", *, image: str = "lidar",
                      hidden: tuple[int, ...] = (256, 256), features: int = 256, epochs: int = 15, seed: int = 0,
                      passes: int = 30, name: str | None = None, progress: bool = True, **fit_options: Any) -> dict[str, Any]:
    """Train the image observation model on ``data`` (collected with ``images``; a folder, or several
    pooled: :class:`pgm_snake.density_data.Pooled`), write it to ``out`` and return its manifest."""
    from pgm_snake.learned_densities import _plots, epoch_bar

    folder = check_output_folder(out)
    pool = Pooled(data)
    for f, m in zip(pool.folders, pool.manifests, strict=True):
        if image not in m.get("images", []):
            raise DataError(f"{f} holds no {image} images; collect them with pgm-snake collect --images {image}")
    tr, va, te = (_split_arrays(pool.trials, idx, image) for idx in (pool.train, pool.validation, pool.test))
    if min(len(tr["x"]), len(va["x"]), len(te["x"])) < 2:
        raise DataError(f"{data}: too few images (training {len(tr['x'])}, validation {len(va['x'])}, test {len(te['x'])})")
    bar, tick = epoch_bar(f"fit {IMAGE_KIND} ({variant})", progress)
    with torch.random.fork_rng(devices=[]):
        res = fit_image(tr["images"], tr["x"], va["images"], va["x"], variant, hidden=hidden, features=features, epochs=epochs,
                        seed=seed, passes=passes, progress=tick, **fit_options)
    bar.close()
    d = res.density
    with torch.no_grad():
        feats = torch.cat([d.features(te["images"][s : s + 256]) for s in range(0, len(te["images"]), 256)])
        mean, std = d.moments_of_features(feats)
    x, q = te["x"], te["q"]
    fitted = torch.isfinite(q).all(-1).all(-1)  # updates with a shape fitted from the joint angles
    sigma_o = GaussianObservation().sigma_o
    inside = ~d.outside(feats)
    prior_mean, prior_std = tr["x"].mean(0), tr["x"].std(0)
    scores = {
        "learned": image_score(d, te["images"], x),
        "learned_where_fitted": _gaussian_score(x[fitted], mean[fitted], std[fitted]),
        "analytic": _gaussian_score(x[fitted], q[fitted], torch.full_like(q[fitted], sigma_o)),
        "no_image": _gaussian_score(x, prior_mean.expand_as(x), prior_std.expand_as(x)),
        "learned_inside_range": _gaussian_score(x[inside], mean[inside], std[inside]) if int(inside.sum()) >= 2 else None,
        "test_inside_range_fraction": float(inside.float().mean()),
    }
    cal = _coverage(x, mean, std)
    cal_analytic = _coverage(x[fitted], q[fitted], torch.full_like(q[fitted], sigma_o))
    lc_png, cal_png = _plots(res.curve, cal, cal_analytic, f"{IMAGE_KIND}, {variant}: {len(tr['x'])} training images")
    rows = io.StringIO()
    w = csv.DictWriter(rows, fieldnames=["epoch", "train_nll", "val_log_lik"])
    w.writeheader()
    w.writerows(res.curve)
    size = tr["images"].shape[1]
    d.manifest = {
        "name": name or f"{IMAGE_KIND}-{variant}", "kind": IMAGE_KIND, "variant": variant, "image": image,
        "what": "image observation model p(x | image): the executed shape read off a sensor image (Section 4.2.4)",
        "stand_in": "GaussianObservation around the shape fitted from the joint angles", "seed": seed,
        "data": pool.record({"train": len(tr["x"]), "validation": len(va["x"]), "test": len(te["x"])}),
        "architecture": {"input": f"{size}x{size}x3 uint8", "encoder": "5 stride-2 convolutions, a linear layer to the features",
                         "outputs": f"mean and std of {d.joints} x 2", "activation": "relu", **res.hyper},
        "epochs": epochs, "scores": scores, "calibration": {"learned": cal, "analytic": cal_analytic},
    }
    save_image_density(folder, d, write_bytes_atomic, extra={"curve.csv": rows.getvalue().encode(),
                                                            "learning_curve.png": lc_png, "calibration.png": cal_png})
    return load_image_density(folder).manifest
