"""Make the learned densities that ship with the package (``--densities thesis``) and their report.

The protocol, fixed before any fit (issue 15): 25 trials of CenBC on the training scene
``train-2`` (seeds 0-24, exploration 0.15 rad), the trials split by :func:`split_trials` (test:
the last five), both kinds fitted with both variants at the thesis's size (two layers of 256),
every score on the test trials. The dropout variant ships (moment tables and manifests; the
networks stay in the work folder). Each step is skipped when its output exists, so the script
resumes.

    python bench/thesis_densities.py [--work runs/densities]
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
from pgm_snake.learned_densities import THESIS_SET, density_report, fit_density  # noqa: E402

KINDS, VARIANTS = ("observation", "inter-link"), ("dropout", "pyro")
SHIPPED = ("manifest.json", "moments.pt", "curve.csv", "learning_curve.png", "calibration.png")
COMMAND = "pgm-snake collect --scene train-2 --trials 25 --out WORK/train-2"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", default="runs/densities")
    ap.add_argument("--report", default=None, help="also write the scores table to this file")
    a = ap.parse_args()
    work = Path(a.work)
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
    rows = {f"{kind} ({variant})": work / f"full-{variant}" / kind for variant in VARIANTS for kind in KINDS}
    text = ("Held-out scores of the learned densities (`python bench/thesis_densities.py`): 25 trials of CenBC on "
            "`train-2`, the last five the test set; log-likelihood per sample (nats, two numbers per sample), and "
            "the share of test components inside the central 95 % predictive interval.\n\n" + density_report(rows) + "\n")
    if a.report:
        write_text_atomic(a.report, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
