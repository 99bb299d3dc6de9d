"""Benchmark (issue 15): the learned densities against the analytic ones, side by side in one run,
on one core.

1. The observation density alone for 500 particles x 8 links (the per-step evaluation a filter
   makes): the learned one (the moment table interpolated, one lookup per particle and link)
   against the Gaussian (5.2.3). Goal: the learned one within 1 ms.
2. A whole DisBC step (90 and 500 particles, 8 links, exact messages) with the learned observation
   and inter-link likelihood against the analytic ones, and a CenBC step (300 particles) with the
   learned observation against the Gaussian.
3. The image observation model (Section 4.2.4) per frame: decoding a 128x128x3 LiDAR image and
   weighing 500 particles x 8 links, for the shipped model (``thesis-image``) and, where
   ``--image-full`` names one, the thesis-size model; and a DecBC step (300 particles) with it
   against the Gaussian observation. Goal: under 5 ms per frame.
4. The learned object-link stimulus (``thesis-stimulus``) for 500 particles x 8 links, each link
   against one obstacle: the posture (gap and bearing) and the table lookup against the (3.14)
   kernel on the gap; and CenBC and DecBC steps (300 particles) among pegs with it against the
   kernel. Goal: the learned one within 1 ms.

    python bench/learned_densities.py [--densities thesis] [--repeats 200] [--image-full FOLDER]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from inference import compile_filter  # noqa: E402
from inference.base import Prior  # noqa: E402
from models.densities import GaussianObservation  # noqa: E402
from models.image_density import ImageObservation  # noqa: E402
from models.kinematics import SnakeGeometry  # noqa: E402
from models.learned import LearnedObservation  # noqa: E402
from models.zoo import controller_model  # noqa: E402
from pgm_snake.learned_densities import attach_learned, load_any_density, load_density_set  # noqa: E402


def timed(fn, repeats: int) -> float:
    for _ in range(10):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return 1000 * statistics.median(out)


def filter_step_ms(model, backend: str, particles: int, repeats: int, frames: list[torch.Tensor] | None = None) -> float:
    extra = {"messages": "exact"} if backend == "distributed" else {"geometry": SnakeGeometry(n_joints=8)}
    f = compile_filter(model, backend=backend, particles=particles, seed=0, **extra)
    f.init(Prior(torch.full((8, 2), 0.4), torch.full((8, 2), 0.05)))
    g = torch.Generator().manual_seed(0)
    qs = frames or [0.4 + 0.05 * torch.randn(8, 2, generator=g) for _ in range(16)]
    k = iter(range(10**9))
    return timed(lambda: f.step(qs[next(k) % 16], None), repeats)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--densities", default="thesis")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--image-full", default="runs/densities/full-dropout/image-observation",
                    help="a thesis-size image model to time beside the shipped one (skipped when missing)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    learned = load_density_set(a.densities)
    g = torch.Generator().manual_seed(0)
    x = 0.4 + 0.1 * torch.randn(500, 8, 2, generator=g)
    q = 0.4 + 0.1 * torch.randn(8, 2, generator=g)
    gauss, mine = GaussianObservation(), LearnedObservation(learned["observation"])
    t_gauss = timed(lambda: gauss.log_prob(q, x), a.repeats)
    t_mine = timed(lambda: mine.log_prob(q, x), a.repeats)
    print(f"observation density, 500 particles x 8 links, one core: Gaussian (5.2.3) {t_gauss:.3f} ms, "
          f"learned {t_mine:.3f} ms (ratio {t_mine / t_gauss:.1f}; goal: learned <= 1 ms)")
    for name, backend, n in (("disbc", "distributed", 90), ("disbc", "distributed", 500), ("cenbc", "sis", 300)):
        base = controller_model(name, 8)
        with_learned, _ = attach_learned(base, learned)
        t0 = filter_step_ms(base, backend, n, a.repeats // 4)
        t1 = filter_step_ms(with_learned, backend, n, a.repeats // 4)
        print(f"{name} step, {n} particles, 8 links: analytic {t0:.3f} ms, learned {t1:.3f} ms (ratio {t1 / t0:.2f})")
    image_models = {"shipped (thesis-image)": load_density_set("thesis-image")["image-observation"]}
    if Path(a.image_full).is_dir():
        image_models["thesis size"] = load_any_density(a.image_full)
    frames = lidar_frames(16)
    for label, d in image_models.items():
        obs = ImageObservation(d)
        k = iter(range(10**9))
        t_img = timed(lambda obs=obs: obs.log_prob(frames[next(k) % 16], x), a.repeats)
        print(f"image observation, {label}, one frame + 500 particles x 8 links: {t_img:.3f} ms against the Gaussian's "
              f"{t_gauss:.3f} ms (goal: under 5 ms per frame)")
    base = controller_model("decbc", 8)
    with_image, _ = attach_learned(base, {"image-observation": image_models["shipped (thesis-image)"]})
    t0 = filter_step_ms(base, "decoupled", 300, a.repeats // 4)
    t1 = filter_step_ms(with_image, "decoupled", 300, a.repeats // 4, frames)
    print(f"decbc step, 300 particles, 8 links: Gaussian observation {t0:.3f} ms, image model {t1:.3f} ms (ratio {t1 / t0:.2f})")
    stimulus_timings(a.repeats)
    return 0


def stimulus_timings(repeats: int) -> None:
    """Part 4: the learned object-link stimulus against the (3.14) kernel."""
    from inference.base import Surroundings
    from models.densities import relative_posture, repulsion_log_factor, stimulus_log_factor

    st = load_density_set("thesis-stimulus")["object-link"]
    g = torch.Generator().manual_seed(1)
    xy = torch.randn(500, 8, 2, generator=g) * 0.3
    heading = torch.randn(500, 8, generator=g)
    centres, radii = torch.randn(8, 2, generator=g) * 0.3, torch.full((8,), 0.05)

    def kernel():
        return repulsion_log_factor(torch.linalg.vector_norm(centres - xy, dim=-1) - radii, 0.15, 1.001)

    def learned():
        gap, bearing = relative_posture(xy, heading, centres, radii)
        return stimulus_log_factor(gap, bearing, 0.15, 1.001, st)

    t0, t1 = timed(kernel, repeats), timed(learned, repeats)
    print(f"object-link stimulus, 500 particles x 8 links: (3.14) kernel {t0:.3f} ms, learned {t1:.3f} ms "
          f"(ratio {t1 / t0:.1f}; goal: learned <= 1 ms)")
    body = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(9)])
    pegs = torch.tensor([[0.4, 0.2], [0.5, -0.25], [-0.4, 0.3], [-1.0, -0.3], [0.9, 0.0]])
    s = Surroundings(body, torch.zeros(9), 0.0, torch.tensor([3.0, 0.0]), pegs, torch.full((5,), 0.05))
    for name, backend, extra in (("cenbc", "sis", {}), ("decbc", "decoupled", {"stimulus_link": "nearest"})):
        times = []
        for densities in (None, {"object-link": st}):
            model = controller_model(name, 8)
            if densities:
                model, _ = attach_learned(model, densities)
            f = compile_filter(model, backend=backend, particles=300, seed=0, geometry=SnakeGeometry(n_joints=8), near="predicted",
                               **extra)
            f.init(Prior(torch.full((8, 2), 0.4), torch.full((8, 2), 0.05)))
            times.append(timed(lambda f=f: f.step(torch.full((8, 2), 0.4), s), repeats // 4))
        print(f"{name} step among 5 pegs, 300 particles, 8 links: (3.14) kernel {times[0]:.3f} ms, learned stimulus "
              f"{times[1]:.3f} ms (ratio {times[1] / times[0]:.2f})")


def lidar_frames(n: int) -> list[torch.Tensor]:
    """``n`` LiDAR images of the ACM-R5 crawling on the training scene train-2 (0.1 s apart)."""
    from pgm_snake.controllers import make_controller
    from pgm_snake.loop import run_loop
    from robots.sim import SensorConfig, SnakeSim

    sim = SnakeSim("acm-r5", "train-2", seed=0, sensors=SensorConfig(images=("lidar",)))
    out: list[torch.Tensor] = []

    def keep(robot, step, obs):
        if step % 10 == 0 and len(out) < n:
            out.append(torch.as_tensor(obs.images["lidar"], dtype=torch.float32))

    try:
        run_loop(sim, make_controller("serpenoid"), 0.01 * 10 * n + 0.05, reset_seed=0, on_step=keep, stop_at_target=False)
    finally:
        sim.close()
    return out


if __name__ == "__main__":
    sys.exit(main())
