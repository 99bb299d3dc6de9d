"""Fitting, storing and attaching the learned densities (Sections 4.2.4, 5.2.1; :mod:`models.learned`).

:func:`fit_density` trains one kind (``"observation"`` or ``"inter-link"``) on data that
:func:`pgm_snake.density_data.collect` wrote, with MC dropout or a Pyro BNN
(:mod:`models.bnn`). The trials are split before any fit: the last fifth (at least one) is the
held-out test set the scores are reported on; of the others, every fifth is the validation set
that chooses the hyperparameters. The density's folder holds

- ``moments.pt``: the predictive moments on a grid over the training inputs' box (tensors only,
  loaded with ``torch.load(weights_only=True)``); ``network.pt``: the trained weights (tensors);
- ``curve.csv`` and ``learning_curve.png``; ``calibration.png`` (observed against nominal
  coverage of the central predictive intervals on the test trials);
- ``manifest.json`` (written last): the data (folder, scene, seeds, samples), the architecture and
  the chosen hyperparameters, and the held-out scores of the learned density beside its
  analytic stand-in's (``GaussianObservation``, ``GaussianCoupling``) on the same test samples.

The image observation model (``"image-observation"``, :mod:`models.image_density`) is fitted by
:func:`pgm_snake.image_fit.fit_image_density`, which :func:`fit_density` calls for that kind.

A *density set* is a folder with one subfolder per kind (``observation/``, ``inter-link/``,
``image-observation/``), or one density's folder; ``"thesis"``, ``"thesis-image"`` and ``"thesis-stimulus"`` name the
sets that ship with the package (:data:`SHIPPED_SETS`: the learned observation and inter-link
likelihood; the image observation model with the same inter-link likelihood; the object-link
stimulus alone). :func:`attach_learned` puts a set's densities on a model in place of its
observation density, the potentials on its state's lines and the snake input's (3.14) kernel
(``object-link``), so every backend compiles them.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.dbn import DBN
from models.densities import SnakeInput
from models.image_density import IMAGE_KIND, ImageGaussian, ImageObservation, load_image_density
from models.learned import (
    LEARNED_KINDS,
    MNSF_KINDS,
    STIMULUS_KIND,
    DensityFileError,
    LearnedGaussian,
    LearnedStimulus,
    MomentTable,
    as_factor_density,
    load_density,
    save_density,
)
from models.roles import model_roles, state_lines
from pgm_snake.density_data import DataError, Pooled, density_pairs, split_trials
from pgm_snake.files import write_bytes_atomic
from pgm_snake.runs import check_output_folder

__all__ = ["fit_density", "load_density_set", "load_any_density", "FIT_KINDS", "attach_learned", "THESIS_SET", "SHIPPED_SETS",
           "split_trials", "analytic_moments", "DensitySet", "describe_set", "density_report"]

#: the learned densities that ship with the package (``--densities thesis``): small networks trained
#: on the training scenes (``bench/learned_densities.py`` remakes them; their manifests say how)
THESIS_SET = Path(__file__).parent / "data" / "densities" / "thesis"
#: the sets that ship, by name (``--densities NAME``); ``bench/thesis_densities.py`` makes them
#: (``thesis-stimulus``: the learned object-link stimulus alone, on the analytic observation;
#: ``thesis-mnsf``: DecBC's three learned MNSF terms, the stimulus, link constraint and propagation)
SHIPPED_SETS = {"thesis": THESIS_SET, "thesis-image": THESIS_SET.parent / "thesis-image",
                "thesis-stimulus": THESIS_SET.parent / "thesis-stimulus", "thesis-mnsf": THESIS_SET.parent / "thesis-mnsf"}

DensitySet = dict[str, LearnedGaussian | LearnedStimulus | ImageGaussian]
#: every kind :func:`fit_density` trains
FIT_KINDS = (*LEARNED_KINDS, STIMULUS_KIND, IMAGE_KIND)


#: the narrowest side (rad) of the box the moments are tabulated on
MIN_BOX_WIDTH = 0.1


def input_box(x: torch.Tensor) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The box the training inputs ``[N, D]`` span: their 0.5 and 99.5 percentiles, each side at
    least :data:`MIN_BOX_WIDTH` wide (a component the data hold nearly constant, e.g. the amplitude
    at the gait's cap, gets a box around its value).

    >>> lo, hi = input_box(torch.tensor([[0.6, -0.2], [0.6, 0.3]]))
    >>> [round(v, 4) for v in lo], [round(v, 4) for v in hi]
    ([0.55, -0.1975], [0.65, 0.2975])
    """
    lo = torch.quantile(x, 0.005, dim=0)
    hi = torch.quantile(x, 0.995, dim=0)
    mid, half = (lo + hi) / 2, torch.clamp((hi - lo) / 2, min=MIN_BOX_WIDTH / 2)
    return tuple((mid - half).tolist()), tuple((mid + half).tolist())


def analytic_moments(kind: str) -> Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
    """The analytic stand-in's moments: ``N(y; x, s^2)`` with ``s`` the kind's default std."""
    std = float(LEARNED_KINDS[kind]["fallback_std"])
    return lambda x: (x, torch.full_like(x, std))


def _stack(parts: Mapping[Any, tuple[np.ndarray, np.ndarray]], idx: list[Any]) -> tuple[torch.Tensor, torch.Tensor]:
    x = np.concatenate([parts[i][0] for i in idx]) if idx else np.zeros((0, 2))
    y = np.concatenate([parts[i][1] for i in idx]) if idx else np.zeros((0, 2))
    return torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)


def _png(fig: Any) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def fit_files(curve: list[dict[str, float]], state: Mapping[str, torch.Tensor]) -> dict[str, bytes]:
    """A fit's ``curve.csv`` (epoch, training loss, validation log-likelihood) and ``network.pt``
    (the trained tensors) as the bytes of a density's folder."""
    rows = io.StringIO()
    w = csv.DictWriter(rows, fieldnames=["epoch", "train_nll", "val_log_lik"])
    w.writeheader()
    w.writerows(curve)
    net = io.BytesIO()
    torch.save(dict(state), net)
    return {"network.pt": net.getvalue(), "curve.csv": rows.getvalue().encode()}


def learning_curve_png(curve: list[dict[str, float]], title: str, ylabel: str = "log-likelihood per sample") -> bytes:
    """A fit's learning curve (training and validation log-likelihood per epoch) as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ep = [c["epoch"] for c in curve]
    ax.plot(ep, [-c["train_nll"] for c in curve], label="training (log-lik per sample)")
    ax.plot(ep, [c["val_log_lik"] for c in curve], label="validation (predictive log-lik)")
    ax.set_xlabel("epoch")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def _plots(curve: list[dict[str, float]], calibration: list[tuple[float, float]], analytic_cal: list[tuple[float, float]],
           title: str) -> tuple[bytes, bytes]:
    import matplotlib.pyplot as plt

    lc = learning_curve_png(curve, title)
    fig, ax = plt.subplots(figsize=(4, 4))
    ax.plot([0, 1], [0, 1], "k:", lw=1, label="ideal")
    ax.plot(*zip(*calibration, strict=False), "o-", label="learned")
    ax.plot(*zip(*analytic_cal, strict=False), "s--", label="analytic stand-in")
    ax.set_xlabel("nominal coverage of the central interval")
    ax.set_ylabel("observed coverage (test trials)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return lc, _png(fig)


def epoch_bar(desc: str, progress: bool) -> tuple[Any, Callable[[dict[str, float]], None]]:
    """A progress bar over a fit's epochs and the callback that advances it (with the validation score)."""
    from tqdm import tqdm

    bar = tqdm(disable=not progress, desc=desc, unit="epoch")

    def tick(row: dict[str, float]) -> None:
        bar.update(1)
        bar.set_postfix(val_log_lik=f"{row['val_log_lik']:.3f}")

    return bar, tick


def fit_density(kind: str, data: str | Path | Sequence[str | Path], out: str | Path, variant: str = "dropout", *, hidden: tuple[int, ...] = (256, 256),
                epochs: int | None = None, seed: int = 0, grid: int = 64, passes: int | None = None, name: str | None = None,
                progress: bool = True, **fit_options: Any) -> dict[str, Any]:
    """Train the ``kind`` density on the collected ``data`` (a folder, or several pooled:
    :class:`pgm_snake.density_data.Pooled`), write it to ``out`` and return its manifest.
    ``epochs`` (default 40) and ``passes`` (MC passes, default 100) per candidate; for
    ``"image-observation"`` :func:`pgm_snake.image_fit.fit_image_density` runs with these options
    (``epochs`` default 15, ``passes`` 30; ``grid`` does not apply)."""

    from models.bnn import coverage_curve, fit, score

    if kind == IMAGE_KIND:
        from pgm_snake.image_fit import fit_image_density

        return fit_image_density(data, out, variant, hidden=hidden, seed=seed, name=name, progress=progress,
                                 epochs=15 if epochs is None else epochs, passes=30 if passes is None else passes, **fit_options)
    epochs, passes = (40 if epochs is None else epochs), (100 if passes is None else passes)
    if kind == STIMULUS_KIND:
        from pgm_snake.stimulus_fit import fit_stimulus

        return fit_stimulus(data, out, variant, hidden=hidden, epochs=epochs, seed=seed, grid=grid, passes=passes, name=name,
                            progress=progress, **fit_options)
    if kind not in LEARNED_KINDS:
        raise DataError(f"unknown density kind {kind!r}; the toolkit learns: {', '.join(FIT_KINDS)}")
    if not (isinstance(grid, int) and grid >= 2):
        raise DataError(f"grid must be a whole number of at least 2 nodes per input, got {grid!r}")
    folder = check_output_folder(out)
    pool = Pooled(data)
    parts = {key: density_pairs(t, kind) for key, t in pool.trials.items()}
    (x, y), (xv, yv), (xt, yt) = _stack(parts, pool.train), _stack(parts, pool.validation), _stack(parts, pool.test)
    if min(len(x), len(xv), len(xt)) < 2:
        raise DataError(f"{data}: too few samples for {kind} (training {len(x)}, validation {len(xv)}, test {len(xt)})")
    bar, tick = epoch_bar(f"fit {kind} ({variant})", progress)
    with torch.random.fork_rng(devices=[]):
        res = fit(x, y, xv, yv, variant, hidden=hidden, epochs=epochs, seed=seed, passes=passes, progress=tick, **fit_options)
        lo, hi = input_box(x)
        table = MomentTable.from_function(res.moments, lo, hi, (grid, grid))
    bar.close()
    density = LearnedGaussian(kind, table, float(LEARNED_KINDS[kind]["fallback_std"]))
    tabled = density.moments
    scores = {"learned": score(tabled, xt, yt), "learned_network": score(res.moments, xt, yt),
              "analytic": score(analytic_moments(kind), xt, yt)}
    inside = table.inside(xt)
    scores["learned_inside_range"] = score(tabled, xt[inside], yt[inside]) if int(inside.sum()) >= 2 else None
    scores["test_inside_range_fraction"] = float(inside.float().mean())
    cal, cal_analytic = coverage_curve(tabled, xt, yt), coverage_curve(analytic_moments(kind), xt, yt)
    title = f"{kind}, {variant}: {len(x)} training samples"
    lc_png, cal_png = _plots(res.curve, cal, cal_analytic, title)
    manifest = {
        "name": name or f"{kind}-{variant}", "kind": kind, "what": LEARNED_KINDS[kind]["what"], "variant": variant,
        "stand_in": LEARNED_KINDS[kind]["stand_in"], "seed": seed,
        "data": pool.record({"train": len(x), "validation": len(xv), "test": len(xt)}),
        "architecture": {"inputs": 2, "outputs": "mean and std of 2", "hidden": list(hidden), "activation": "relu",
                         "residual": "the mean is x + r(x)", **res.hyper},
        "candidates": res.candidates, "epochs": epochs, "scores": scores,
        "calibration": {"learned": cal, "analytic": cal_analytic},
    }
    density = LearnedGaussian(kind, table, density.fallback_std, manifest)
    save_density(folder, density, write_bytes_atomic,
                 extra={**fit_files(res.curve, res.state), "learning_curve.png": lc_png, "calibration.png": cal_png})
    return load_density(folder).manifest  # as stored


def load_density_set(spec: str | Path | Mapping[str, LearnedGaussian]) -> DensitySet:
    """A density set by name (:data:`SHIPPED_SETS`: ``"thesis"``, ``"thesis-image"``), folder (one subfolder per kind, or one density's folder),
    or as a mapping of kind to density already loaded."""
    if isinstance(spec, Mapping):
        out = dict(spec)
    else:
        path = SHIPPED_SETS.get(str(spec), Path(spec))
        if not path.is_dir():
            raise DensityFileError(f"no learned densities at {spec!r}: give {' or '.join(map(repr, SHIPPED_SETS))} or a folder "
                                   f"that pgm-snake fit-density wrote")
        if (path / "manifest.json").is_file():
            d = load_any_density(path)
            out = {d.kind: d}
        else:
            out = {sub.name: load_any_density(sub) for sub in sorted(path.iterdir()) if (sub / "manifest.json").is_file()}
            if not out:
                raise DensityFileError(f"{path} holds no learned density (no manifest.json in it or in its subfolders)")
    for kind, d in out.items():
        if not isinstance(d, (LearnedGaussian, LearnedStimulus, ImageGaussian)) or d.kind != kind:
            raise DensityFileError(f"the density set's {kind!r} entry is a {getattr(d, 'kind', type(d).__name__)!r} density")
    if "observation" in out and IMAGE_KIND in out:
        raise DensityFileError("a density set holds one observation likelihood: an 'observation' or an 'image-observation' "
                               "density, not both")
    return out


def load_any_density(folder: str | Path) -> LearnedGaussian | LearnedStimulus | ImageGaussian:
    """A learned density of any kind, by its manifest's ``kind``."""
    import json

    man = Path(folder) / "manifest.json"
    try:
        kind = json.loads(man.read_text()).get("kind") if man.is_file() else None
    except ValueError as err:
        raise DensityFileError(f"{man} is not valid JSON: {err}") from None
    return load_image_density(folder) if kind == IMAGE_KIND else load_density(folder)


def attach_learned(model: DBN, densities: DensitySet) -> tuple[DBN, list[str]]:
    """A copy of ``model`` with the learned densities in place of its observation density
    (``"observation"``) and its state's line potentials (``"inter-link"``); returns it and what was
    replaced. A kind the model has no factor for is left out (CenBC has no lines); a set of which
    the model takes nothing is refused by name."""
    out = model.resized()
    roles = model_roles(out)
    done: list[str] = []
    for kind, d in densities.items():
        if kind == STIMULUS_KIND or kind in MNSF_KINDS:  # a term of the snake input density becomes the learned one
            field = MNSF_KINDS.get(kind, "stimulus")
            for f in [f for f in out.factors if f.kind == "density" and isinstance(f.density, SnakeInput)]:
                out.density(f.text, dataclasses.replace(f.density, **{field: d}))
                done.append(f"{f.family}: learned {d.name}")
            continue
        fd = ImageObservation(d) if kind == IMAGE_KIND else as_factor_density(d)
        if kind in ("observation", IMAGE_KIND):
            for f in [f for f in out.factors if f.kind == "density" and f.child is not None and f.child.name == roles.observation]:
                out.density(f.text, fd)
                done.append(f"{f.family}: learned {d.name}")
        else:
            for line in state_lines(out, roles.state):
                out.potential(line, fd)
                done.append(f"{line}: learned {d.name}")
    if not done:
        raise DensityFileError(f"{model.name} has no factor for the learned {', '.join(d.name for d in densities.values())} "
                               f"(no observation density, no lines between links)")
    return out, done


def describe_set(densities: DensitySet) -> dict[str, Any]:
    """What a run's config records about its learned densities."""
    return {k: {"name": d.name, "variant": d.manifest.get("variant"), "scores": d.manifest.get("scores", {}).get("learned"),
                "data": {k2: d.manifest.get("data", {}).get(k2) for k2 in ("scene", "robot", "controller")}}
            for k, d in densities.items()}




def density_report(folders: Mapping[str, str | Path]) -> str:
    """A Markdown table of learned densities' held-out scores beside their analytic stand-ins':
    ``folders`` maps a row label to a density folder."""
    head = ("| density | variant | training samples | test samples | held-out log-lik (learned) | (analytic stand-in) | "
            "95 % interval coverage (learned) | (analytic) | inside the training range: coverage | share of test inputs inside |")
    rows = [head, "|" + "---|" * 10]
    for label, folder in folders.items():
        m = load_any_density(folder).manifest
        s = m["scores"]
        if m["kind"] == STIMULUS_KIND:  # a probability: no intervals (its report is stimulus_report)
            rows.append(f"| {label} | {m['variant']} | {m['data']['samples']['train']} | {m['data']['samples']['test']} | "
                        f"{s['learned']['log_lik']:.3f} | {s['analytic']['log_lik']:.3f} | - | - | - | "
                        f"{100 * s['test_inside_range_fraction']:.0f} % |")
            continue
        inside = s.get("learned_inside_range") or {}
        rows.append(f"| {label} | {m['variant']} | {m['data']['samples']['train']} | {m['data']['samples']['test']} | "
                    f"{s['learned']['log_lik']:.3f} | {s['analytic']['log_lik']:.3f} | {100 * s['learned']['coverage_95']:.1f} % | "
                    f"{100 * s['analytic']['coverage_95']:.1f} % | "
                    f"{100 * inside['coverage_95']:.1f} % | {100 * s['test_inside_range_fraction']:.0f} % |" if inside else
                    f"| {label} | {m['variant']} | - | - | - | - | - | - | - | - |")
    return "\n".join(rows)
