"""The one-process-per-link mode gives the numbers of the batched distributed backend, and
survives a worker that dies."""

import pytest
import torch

from inference import Prior, Surroundings
from inference.distributed import DistributedFilter
from inference.workers import ProcessDistributedFilter
from models.densities import RandomWalk
from models.kinematics import SnakeGeometry
from tests.inference.modes import assert_same_steps

CHAIN = {0: (1,), 1: (0, 2), 2: (1,)}


def scene():
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(4)])
    return Surroundings(xy, torch.zeros(4), 0.0, torch.tensor([2.0, 0.0]), torch.tensor([[-0.3, 0.15]]), torch.tensor([0.05]))


def test_worker_processes_match_the_batched_backend_and_survive_a_dead_link():
    kw = dict(sigma_c=0.1, geometry=SnakeGeometry(n_joints=3))
    prior = Prior(torch.full((3, 2), 0.3), torch.full((3, 2), 0.1))
    batched = DistributedFilter(64, CHAIN, RandomWalk(0.05), seed=2, **kw)
    batched.init(prior)
    with ProcessDistributedFilter(64, CHAIN, RandomWalk(0.05), seed=2, timeout=60, processes=3, **kw) as procs:
        procs.init(prior)
        assert_same_steps(batched, procs, scene(), links=3, steps=4)
        procs.kill(0)
        est = procs.step(torch.full((3, 2), 0.3), scene())
        assert (1, 0) in est.info["missing_messages"] and est.info["failed_links"] == [0]
        assert torch.isfinite(est.state).all()


def test_compile_builds_the_process_mode():
    import inference
    from models.zoo import thesis_model

    f = inference.compile(thesis_model("disbc-full"), backend="distributed", particles=16, workers="processes")
    try:
        f.init(Prior(torch.full((3, 2), 0.3), torch.full((3, 2), 0.1)))
        assert torch.isfinite(f.step(torch.full((3, 2), 0.3), scene()).state).all()
    finally:
        f.close()


def test_workers_hosting_groups_of_links_give_the_batched_numbers_and_lose_a_group_together():
    chain = {i: tuple(j for j in (i - 1, i + 1) if 0 <= j < 5) for i in range(5)}
    kw = dict(sigma_c=0.1, geometry=SnakeGeometry(n_joints=5))
    prior = Prior(torch.full((5, 2), 0.3), torch.full((5, 2), 0.1))
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(6)])
    s = Surroundings(xy, torch.zeros(6), 0.0, torch.tensor([2.0, 0.0]), torch.tensor([[-0.5, 0.12]]), torch.tensor([0.05]))
    for scheme in ("exact", "subsample"):
        batched = DistributedFilter(48, chain, RandomWalk(0.05), seed=3, messages=scheme, message_samples=8, **kw)
        batched.init(prior)
        with ProcessDistributedFilter(48, chain, RandomWalk(0.05), seed=3, timeout=60, processes=2, messages=scheme,
                                      message_samples=8, **kw) as procs:
            assert procs.groups == [[0, 1, 2], [3, 4]]
            procs.init(prior)
            a, b = assert_same_steps(batched, procs, s, links=5, seed=1, failed=[4])
            assert a.info["missing_messages"] == b.info["missing_messages"] == [(3, 4)]
    with ProcessDistributedFilter(48, chain, RandomWalk(0.05), seed=3, timeout=60, processes=2, **kw) as procs:
        procs.init(prior)
        procs.kill(4)
        est = procs.step(torch.full((5, 2), 0.3), s)
        assert est.info["failed_links"] == [3, 4] and est.info["missing_messages"] == [(2, 3), (3, 4), (4, 3)]
        assert torch.isfinite(est.state).all()


@pytest.mark.parametrize("prediction, sweep, predictor", [("body", 1, "body"), ("conditional", 2, "body"), ("local", 1, "anchored")])
def test_worker_processes_score_the_body_prediction_of_their_links_as_the_batched_backend(prediction, sweep, predictor):
    """``obstacle_prediction="body"`` in groups of links: each worker predicts the whole body from
    its links' states (its links' global indices), giving the batched numbers; ``"conditional"``:
    each worker holds the other joints at the last estimates the main process sends it, as the
    batched filter holds them at its own; ``predictor="anchored"``: each worker places its links'
    hypotheses of the head by the centroid anchor, as the batched filter does."""
    chain = {i: tuple(j for j in (i - 1, i + 1) if 0 <= j < 4) for i in range(4)}
    kw = dict(sigma_c=0.1, geometry=SnakeGeometry(n_joints=4, anchor="centroid", sweep=sweep), obstacle_prediction=prediction,
              near="predicted", predictor=predictor)
    prior = Prior(torch.full((4, 2), 0.3), torch.full((4, 2), 0.1))
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(5)])
    s = Surroundings(xy, torch.zeros(5), 0.3, torch.tensor([2.0, 0.0]), torch.tensor([[0.1, 0.15], [-0.5, -0.12]]),
                     torch.tensor([0.05, 0.05]))
    batched = DistributedFilter(40, chain, RandomWalk(0.05), seed=5, **kw)
    batched.init(prior)
    with ProcessDistributedFilter(40, chain, RandomWalk(0.05), seed=5, timeout=60, processes=2, **kw) as procs:
        procs.init(prior)
        assert_same_steps(batched, procs, s, links=4, seed=2)
