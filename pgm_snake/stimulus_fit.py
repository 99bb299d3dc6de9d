"""Fitting the learned object-link stimulus (4.15), Fig. 4.5; :class:`models.learned.LearnedStimulus`.

The thesis learns ``p(o^k | v^0)`` with a BNN whose input is the relative posture ``<phi_o, d_o>``
of a link and an object (two layers of 256) and whose output "indicates the possibility of a
particular position of the snake robot"; it does not say more. The toolkit makes that output a
quantity the data define: the probability that a link at bearing ``phi_o`` and gap ``d_o`` from
its nearest obstacle touches an obstacle before the next update (the collected ``link_contact``
labels, :func:`pgm_snake.density_data.stimulus_pairs`), fitted by maximum likelihood (4.21) with
a Bernoulli head (:func:`models.bnn.fit`, MC dropout or the Pyro BNN). A filter weighs a particle
by ``log P(no contact)`` of its predicted links, which is what the (3.14) kernel,
``1 - exp(-d^2 / sigma_r^2) / alpha_r``, is as a probability of no contact; so the two are scored
alike on the held-out trials:

- the learned stimulus (tabulated, as the filters read it; outside its box the (3.14) kernel);
- the analytic stand-in, (3.14) at ``SnakeInput``'s defaults read as that probability;
- the base rate, one probability for every posture (what a stimulus that ignores the posture gets).

The folder gets ``moments.pt`` (the probability on a grid over bearing x gap; tensors only),
``network.pt``, ``curve.csv``, ``learning_curve.png``, ``calibration.png`` (the reliability of the
predicted probabilities on the test trials, beside the analytic kernel's), ``stimulus.png`` (the
learned and the analytic contact probability over the posture) and ``manifest.json`` (last).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.bnn import bernoulli_score, fit, reliability_curve
from models.densities import SnakeInput
from models.learned import STIMULUS_KIND, STIMULUS_WHAT, LearnedStimulus, MomentTable, load_density, save_density
from pgm_snake.density_data import DataError, Pooled, stimulus_pairs
from pgm_snake.files import write_bytes_atomic
from pgm_snake.runs import check_output_folder

__all__ = ["fit_stimulus", "analytic_contact", "stimulus_box"]

Probability = Callable[[torch.Tensor], torch.Tensor]


def analytic_contact(sigma_r: float | None = None, alpha_r: float | None = None) -> Probability:
    """The (3.14) kernel as a contact probability of postures ``[N, 2]`` (bearing, gap):
    ``exp(-max(gap, 0)^2 / sigma_r^2) / alpha_r`` (``SnakeInput``'s defaults), ``[N, 1]``.

    >>> p = analytic_contact(0.15, 1.0)(torch.tensor([[0.0, 0.0], [1.0, 0.15]]))
    >>> [round(float(v), 4) for v in p[:, 0]]
    [1.0, 0.3679]
    """
    s = SnakeInput().sigma_r if sigma_r is None else sigma_r
    a = SnakeInput().alpha_r if alpha_r is None else alpha_r
    return lambda x: (torch.exp(-torch.clamp(x[:, 1:], min=0.0) ** 2 / s**2) / a)


def stimulus_box(x: torch.Tensor) -> tuple[tuple[float, float], tuple[float, float]]:
    """The table's box over (bearing, gap): every bearing, ``[-pi, pi]``; the gaps from the least
    of 0 and the training gaps' 0.5 percentile to their largest.

    >>> stimulus_box(torch.tensor([[0.0, 0.05], [1.0, 0.6]]))
    ((-3.141592653589793, 0.0), (3.141592653589793, 0.6000000238418579))
    """
    lo = min(0.0, float(torch.quantile(x[:, 1], 0.005)))
    return (-math.pi, lo), (math.pi, float(x[:, 1].max()))


def _stack(parts: dict[Any, tuple[np.ndarray, np.ndarray]], idx: list[Any]) -> tuple[torch.Tensor, torch.Tensor]:
    x = np.concatenate([parts[i][0] for i in idx]) if idx else np.zeros((0, 2))
    y = np.concatenate([parts[i][1] for i in idx]) if idx else np.zeros((0, 1))
    return torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)


def _tabled(density: LearnedStimulus) -> Probability:
    """The stimulus as the filters read it: the table inside its box, the (3.14) kernel outside."""
    fallback = analytic_contact()

    def prob(x: torch.Tensor) -> torch.Tensor:
        p, inside = density.contact_probability(x[:, 1], x[:, 0])
        return torch.where(inside, p, fallback(x)[:, 0])[:, None]

    return prob


def _plots(curve: list[dict[str, float]], reliability: dict[str, list[tuple[float, float, int]]], density: LearnedStimulus,
           title: str) -> tuple[bytes, bytes, bytes]:
    import matplotlib.pyplot as plt

    from pgm_snake.learned_densities import _png, learning_curve_png

    lc = learning_curve_png(curve, title, "Bernoulli log-likelihood per sample")
    fig, ax = plt.subplots(figsize=(4, 4))
    ax.plot([0, 1], [0, 1], "k:", lw=1, label="ideal")
    for (label, rows), style in zip(reliability.items(), ("o-", "s--"), strict=False):
        if rows:
            ax.plot([r[0] for r in rows], [r[1] for r in rows], style, label=label)
    ax.set_xlabel("predicted contact probability")
    ax.set_ylabel("observed contact rate (test trials)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    cal = _png(fig)
    t = density.table
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    extent = (t.low[0], t.high[0], t.low[1], t.high[1])
    bearing, gap = torch.meshgrid(torch.linspace(t.low[0], t.high[0], 128), torch.linspace(t.low[1], t.high[1], 128), indexing="ij")
    grid = torch.stack([bearing.reshape(-1), gap.reshape(-1)], -1)
    for ax, (label, prob) in zip(axes, (("learned", _tabled(density)), ("(3.14) at the defaults", analytic_contact())), strict=True):
        img = ax.imshow(prob(grid).reshape(128, 128).T.numpy(), origin="lower", extent=extent, aspect="auto", vmin=0, vmax=1,
                        cmap="magma")
        ax.set_xlabel("bearing phi_o from the link's heading (rad)")
        ax.set_title(f"P(contact): {label}", fontsize=9)
    axes[0].set_ylabel("gap d_o to the obstacle's edge (m)")
    fig.colorbar(img, ax=list(axes), shrink=0.9)
    stim = _png(fig)
    return lc, cal, stim


def fit_stimulus(data: str | Path | Sequence[str | Path], out: str | Path, variant: str = "dropout", *,
                 hidden: tuple[int, ...] = (256, 256), epochs: int = 40, seed: int = 0, grid: int = 64, passes: int = 100,
                 name: str | None = None, progress: bool = True, **fit_options: Any) -> dict[str, Any]:
    """Train the object-link stimulus on ``data`` (a folder, or several pooled), write it to ``out``
    and return its manifest (``pgm-snake fit-density object-link``)."""
    from pgm_snake.learned_densities import epoch_bar, fit_files

    if not (isinstance(grid, int) and grid >= 2):
        raise DataError(f"grid must be a whole number of at least 2 nodes per input, got {grid!r}")
    folder = check_output_folder(out)
    pool = Pooled(data)
    parts = {key: stimulus_pairs(t) for key, t in pool.trials.items()}
    (x, y), (xv, yv), (xt, yt) = _stack(parts, pool.train), _stack(parts, pool.validation), _stack(parts, pool.test)
    if min(len(x), len(xv), len(xt)) < 2:
        raise DataError(f"{data}: too few link postures near obstacles for the object-link stimulus (training {len(x)}, "
                        f"validation {len(xv)}, test {len(xt)}); collect on a scene with obstacles")
    bar, tick = epoch_bar(f"fit {STIMULUS_KIND} ({variant})", progress)
    with torch.random.fork_rng(devices=[]):
        res = fit(x, y, xv, yv, variant, hidden=hidden, epochs=epochs, seed=seed, passes=passes, progress=tick,
                  head="bernoulli", **fit_options)
        lo, hi = stimulus_box(x)
        table = MomentTable.from_function(lambda z: (lambda p, s: (p, s.clamp_min(1e-6)))(*res.moments(z)), lo, hi, (grid, grid))
    bar.close()
    density = LearnedStimulus(table)
    tabled = _tabled(density)
    rate = float(y.mean())
    inside = table.inside(xt)
    scores = {"learned": bernoulli_score(tabled, xt, yt), "learned_network": bernoulli_score(lambda z: res.moments(z)[0], xt, yt),
              "analytic": bernoulli_score(analytic_contact(), xt, yt),
              "base_rate": bernoulli_score(lambda z: torch.full((len(z), 1), rate), xt, yt),
              "test_inside_range_fraction": float(inside.float().mean())}
    reliability = {"learned": reliability_curve(tabled, xt, yt), "analytic (3.14)": reliability_curve(analytic_contact(), xt, yt)}
    title = f"{STIMULUS_KIND}, {variant}: {len(x)} training postures, {100 * rate:.1f} % contacts"
    lc_png, cal_png, stim_png = _plots(res.curve, reliability, density, title)
    manifest = {
        "name": name or f"{STIMULUS_KIND}-{variant}", "kind": STIMULUS_KIND, "what": STIMULUS_WHAT, "variant": variant,
        "stand_in": "the (3.14) kernel at SnakeInput's defaults, read as the probability of no contact", "seed": seed,
        "data": pool.record({"train": len(x), "validation": len(xv), "test": len(xt)}),
        "robot": sorted({m.get("robot") for m in pool.manifests}),
        "architecture": {"inputs": "bearing phi_o (rad), gap d_o (m)", "outputs": "probability of contact (Bernoulli)",
                         "hidden": list(hidden), "activation": "relu", **res.hyper},
        "candidates": res.candidates, "epochs": epochs, "scores": scores,
        "calibration": {k: [list(r) for r in v] for k, v in reliability.items()},
    }
    density = LearnedStimulus(table, manifest)
    save_density(folder, density, write_bytes_atomic,
                 extra={**fit_files(res.curve, res.state), "learning_curve.png": lc_png, "calibration.png": cal_png,
                        "stimulus.png": stim_png})
    return load_density(folder).manifest
