"""Make the learned densities that ship with the package (``--densities thesis``, ``thesis-image``)
and their report.

The protocol, fixed before any fit (issue 15): 25 trials of CenBC on the training scene
``train-2`` (seeds 0-24, exploration 0.15 rad), the trials split by :func:`split_trials` (test:
the last five), both kinds fitted with both variants at the thesis's size (two layers of 256),
every score on the test trials. The dropout variant ships (moment tables and manifests; the
networks stay in the work folder). Each step is skipped when its output exists, so the script
resumes.

The image observation model (``thesis-image``): the same 25 trials of ``train-2`` collected again
with the LiDAR images (the same seeds give the same rollouts), and 10 trials each of the training
scenes ``train-pegs`` and ``train-1`` (seeds 0-9), pooled (each collection split as above: every
scene is in the test set). A model fitted on ``train-2`` alone reads the images of the other
scenes badly (docs/results/learned-densities.md), hence the pool. Both variants are fitted at the
thesis's size (256 features, two layers of 256) and reported; the set that ships holds a smaller
dropout model (128 features, two layers of 128, narrower convolutions: 0.3 MB instead of 1.3 MB)
beside the shipped inter-link likelihood.

The object-link stimulus (``thesis-stimulus``): the same three training scenes and seeds collected
again without images (the collection now records each link's contacts), pooled, both variants
fitted at the thesis's size (two layers of 256) with a Bernoulli head; the dropout one ships (its
probability table, 32 kB). The MNSF's link constraint and stimulus propagation (``thesis-mnsf``):
the same collections, the increments of neighbouring joints between updates (the propagation's
where the joint's link lies within 0.3 m of an obstacle), both variants at the thesis's size;
the set ships the dropout ones with the object-link stimulus, DecBC's three learned terms.

    python bench/thesis_densities.py [--work runs/densities] [--only image|tables|stimulus]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pgm_snake.density_data import collect  # noqa: E402
from pgm_snake.files import write_text_atomic  # noqa: E402
from pgm_snake.learned_densities import SHIPPED_SETS, THESIS_SET, density_report, fit_density  # noqa: E402

KINDS, VARIANTS = ("observation", "inter-link"), ("dropout", "pyro")
SHIPPED = ("manifest.json", "moments.pt", "curve.csv", "learning_curve.png", "calibration.png")
COMMAND = "pgm-snake collect --scene train-2 --trials 25 --out WORK/train-2"
#: the image model's collections: scene -> trials (seeds 0..n-1)
IMAGE_SCENES = {"train-2": 25, "train-pegs": 10, "train-1": 10}
IMAGE_COMMAND = "; ".join(f"pgm-snake collect --scene {s} --trials {n} --images lidar --out WORK/{s}-lidar" for s, n in IMAGE_SCENES.items())
IMAGE_FILES = ("manifest.json", "image-model.pt", "curve.csv", "learning_curve.png", "calibration.png")
#: the shipped image model's size (the thesis's is 256 features and two layers of 256)
SMALL_IMAGE = {"features": 128, "hidden": (128, 128), "channels": (8, 16, 16, 16, 16)}


def complete(folder: Path) -> bool:
    return (folder / "manifest.json").is_file() and bool(json.loads((folder / "manifest.json").read_text()).get("complete"))


def image_models(work: Path) -> dict[str, Path]:
    """Collect the images, fit both variants at the thesis's size and the small shipped one, ship it."""
    data = [work / f"{scene}-lidar" for scene in IMAGE_SCENES]
    for (scene, n), folder in zip(IMAGE_SCENES.items(), data, strict=True):
        if not complete(folder):
            collect(scene, n, folder, images=("lidar",))
    rows = {}
    for variant in VARIANTS:
        out = work / f"full-{variant}" / "image-observation"
        if not (out / "manifest.json").is_file():
            fit_density("image-observation", data, out, variant, name=f"thesis-image-observation-{variant}")
        rows[f"image-observation ({variant}, 256)"] = out
    small = work / "small-dropout" / "image-observation"
    if not (small / "manifest.json").is_file():
        fit_density("image-observation", data, small, "dropout", name="thesis-image-observation", **SMALL_IMAGE)
    rows["image-observation (dropout, 128: ships)"] = small
    dst = SHIPPED_SETS["thesis-image"]
    (dst / "image-observation").mkdir(parents=True, exist_ok=True)
    for name in IMAGE_FILES:
        shutil.copyfile(small / name, dst / "image-observation" / name)
    m = json.loads((dst / "image-observation" / "manifest.json").read_text())
    m["data"]["folder"] = IMAGE_COMMAND
    m["shipped"] = "the small dropout model (bench/thesis_densities.py); the thesis-size models stay in its work folder"
    write_text_atomic(dst / "image-observation" / "manifest.json", json.dumps(m, indent=2) + "\n")
    shutil.copytree(THESIS_SET / "inter-link", dst / "inter-link", dirs_exist_ok=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", default="runs/densities")
    ap.add_argument("--report", default=None, help="also write the scores table to this file")
    ap.add_argument("--only", choices=["image", "tables", "stimulus"], default=None,
                    help="only the image observation model, only the tabulated densities, or only the object-link stimulus")
    a = ap.parse_args()
    work = Path(a.work)
    rows = tabulated(work) if a.only in (None, "tables") else {}
    if a.only in (None, "image"):
        rows.update(image_models(work))
    if a.only in (None, "stimulus"):
        rows.update(stimulus_models(work))
    text = ("Held-out scores of the learned densities (`python bench/thesis_densities.py`): 25 trials of CenBC on "
            "`train-2`, the last five the test set; log-likelihood per sample (nats, two numbers per sample), and "
            "the share of test components inside the central 95 % predictive interval. The image observation model's "
            "analytic stand-in is the Gaussian observation around the shape fitted from the joint angles; its "
            "'inside the training range' counts the frames whose features stay inside the training images' range.\n\n"
            + density_report(rows) + "\n")
    if a.report:
        write_text_atomic(a.report, text)
    print(text)
    return 0


STIMULUS_COMMAND = "; ".join(f"pgm-snake collect --scene {s} --trials {n} --out WORK/{s}-contacts" for s, n in IMAGE_SCENES.items())
#: DecBC's learned MNSF terms (4.15): the object-link stimulus, the link constraint, the stimulus propagation
MNSF_KINDS = ("object-link", "link-constraint", "stimulus-propagation")
STIMULUS_FILES = ("manifest.json", "moments.pt", "curve.csv", "learning_curve.png", "calibration.png", "stimulus.png")


def stimulus_models(work: Path) -> dict[str, Path]:
    """Collect the contacts, fit the object-link stimulus with both variants, ship the dropout one."""
    data = [work / f"{scene}-contacts" for scene in IMAGE_SCENES]
    for (scene, n), folder in zip(IMAGE_SCENES.items(), data, strict=True):
        if not complete(folder):
            collect(scene, n, folder)
    rows = {}
    for kind in MNSF_KINDS:
        for variant in VARIANTS:
            out = work / f"full-{variant}" / kind
            if not (out / "manifest.json").is_file():
                fit_density(kind, data, out, variant, name=f"thesis-{kind}-{variant}")
            rows[f"{kind} ({variant})"] = out
    for set_name, kinds in (("thesis-stimulus", MNSF_KINDS[:1]), ("thesis-mnsf", MNSF_KINDS)):
        for kind in kinds:
            dst = SHIPPED_SETS[set_name] / kind
            dst.mkdir(parents=True, exist_ok=True)
            files = STIMULUS_FILES if kind == "object-link" else SHIPPED
            for name in files:
                shutil.copyfile(work / "full-dropout" / kind / name, dst / name)
            m = json.loads((dst / "manifest.json").read_text())
            m["name"] = f"thesis-{kind}"
            m["data"]["folder"] = STIMULUS_COMMAND
            m["shipped"] = "table and manifest; the network's weights stay with bench/thesis_densities.py's work folder"
            write_text_atomic(dst / "manifest.json", json.dumps(m, indent=2) + "\n")
    return rows


def tabulated(work: Path) -> dict[str, Path]:
    """The observation and inter-link densities: collect, fit both variants, ship the dropout one."""
    data = work / "train-2"
    if not (data / "manifest.json").is_file() or not json.loads((data / "manifest.json").read_text()).get("complete"):
        collect("train-2", 25, data)
    for variant in VARIANTS:
        for kind in KINDS:
            out = work / f"full-{variant}" / kind
            if not (out / "manifest.json").is_file():
                fit_density(kind, data, out, variant, name=f"thesis-{kind}-{variant}")
    for kind in KINDS:  # ship the dropout variant: tables and manifests only
        src, dst = work / "full-dropout" / kind, THESIS_SET / kind
        dst.mkdir(parents=True, exist_ok=True)
        for name in SHIPPED:
            shutil.copyfile(src / name, dst / name)
        m = json.loads((dst / "manifest.json").read_text())
        m["name"] = f"thesis-{kind}"
        m["data"]["folder"] = COMMAND  # not this machine's path
        m["shipped"] = "moment table and manifest; the network's weights stay with bench/thesis_densities.py's work folder"
        write_text_atomic(dst / "manifest.json", json.dumps(m, indent=2) + "\n")
    return {f"{kind} ({variant})": work / f"full-{variant}" / kind for variant in VARIANTS for kind in KINDS}


if __name__ == "__main__":
    sys.exit(main())
