"""The Ray mode of the distributed backend (``workers="ray"``) on a local Ray: the batched mode's
numbers, neighbour particles actor to actor, and a killed actor tolerated, restarted, restored."""

import pytest
import torch

pytest.importorskip("ray", reason="Ray is the optional [cluster] extra")

from inference import Prior, Surroundings  # noqa: E402
from inference.distributed import DistributedFilter  # noqa: E402
from inference.ray_workers import RayDistributedFilter  # noqa: E402
from models.densities import RandomWalk  # noqa: E402
from models.kinematics import SnakeGeometry  # noqa: E402
from tests.inference.modes import assert_same_steps  # noqa: E402

CHAIN = {0: (1,), 1: (0, 2), 2: (1,)}


def scene():
    xy = torch.stack([torch.tensor([-0.2 * i, 0.0]) for i in range(4)])
    return Surroundings(xy, torch.zeros(4), 0.0, torch.tensor([2.0, 0.0]), torch.tensor([[-0.3, 0.15]]), torch.tensor([0.05]))



def test_ray_actors_give_the_batched_numbers_and_survive_a_killed_actor(local_ray):
    kw = dict(sigma_c=0.1, geometry=SnakeGeometry(n_joints=3), messages="exact")
    prior = Prior(torch.full((3, 2), 0.3), torch.full((3, 2), 0.1))
    batched = DistributedFilter(64, CHAIN, RandomWalk(0.05), seed=2, **kw)
    batched.init(prior)
    with RayDistributedFilter(64, CHAIN, RandomWalk(0.05), seed=2, timeout=60, **kw) as actors:
        actors.init(prior)
        _, b = assert_same_steps(batched, actors, scene(), links=3)
        before = b.particles[0].clone()
        actors.kill(0)
        est = actors.step(torch.full((3, 2), 0.3), scene())
        assert (1, 0) in est.info["missing_messages"] and est.info["failed_links"] == [0]
        torch.testing.assert_close(est.particles[0], before)  # its last estimate kept
        est = actors.step(torch.full((3, 2), 0.3), scene())  # restarted by Ray, given its particles back
        assert est.info["failed_links"] == [] and est.info["missing_messages"] == []
        assert torch.isfinite(est.state).all()


def test_compile_builds_the_ray_mode(local_ray):
    import inference
    from models.zoo import thesis_model

    f = inference.compile(thesis_model("disbc-full"), backend="distributed", particles=32, workers="ray")
    try:
        est = f.init(Prior(torch.full((3, 2), 0.3), torch.full((3, 2), 0.1)))
        assert est.state.shape == (3, 2)
        assert f.step(torch.full((3, 2), 0.3)).state.shape == (3, 2)
    finally:
        f.close()



def test_ray_actors_with_learned_densities_give_the_batched_numbers(local_ray):
    import inference
    from models.image_density import ImageObservation
    from tests.inference.test_learned_backends import constant_image_model, learned_coupling, learned_obs, with_learned

    tabled = learned_obs(shift=(0.05, -0.02), std=0.08, tilt=0.4)
    image = ImageObservation(constant_image_model(torch.full((4, 2), 0.35), 0.1))
    for obs, frame in ((tabled, None), (image, torch.zeros(32, 32, 3))):
        model = with_learned("disbc", obs=obs, coupling=learned_coupling(std=0.15))
        batched = inference.compile(model, backend="distributed", particles=32, seed=5, messages="exact")
        actors = inference.compile(model, backend="distributed", particles=32, seed=5, messages="exact", workers="ray")
        try:
            prior = Prior(torch.full((4, 2), 0.3), torch.full((4, 2), 0.1))
            batched.init(prior)
            actors.init(prior)
            if frame is None:
                assert_same_steps(batched, actors, None, links=4, steps=2)
            else:  # every actor decodes the whole frame and weighs its own link
                a, b = batched.step(frame, None), actors.step(frame, None)
                torch.testing.assert_close(a.state, b.state, atol=1e-5, rtol=1e-5)
        finally:
            actors.close()


def test_dcrls_per_link_coach_on_ray_actors_gives_the_batched_numbers(local_ray):
    """Each link's action goes to its actor: the batched filter's numbers at random actions."""
    import inference
    from models.zoo import link_coach_model

    prior = Prior(torch.full((3, 2), 0.3), torch.full((3, 2), 0.05))
    batched = inference.compile(link_coach_model(3, 0.8), backend="distributed", particles=24, seed=6, messages="exact")
    actors = inference.compile(link_coach_model(3, 0.8), backend="distributed", particles=24, seed=6, messages="exact",
                               workers="ray")
    try:
        batched.init(prior)
        actors.init(prior)
        assert_same_steps(batched, actors, None, links=3, steps=2, seed=3, actions=True)
    finally:
        actors.close()
