"""The image observation model (models.image_density): the one evaluation form of both variants,
training that reads a shape off an image, storage that never unpickles, and the factor that moves
the weights towards the decoded shape."""

from __future__ import annotations

import math

import pytest
import torch

from models.image_density import (
    OUT_OF_RANGE_SHARE,
    ImageEncoder,
    ImageGaussian,
    ImageObservation,
    fit_image,
    image_score,
    load_image_density,
    save_image_density,
)
from models.learned import DensityFileError


def constant_density(mean: torch.Tensor, std: torch.Tensor, size: int = 32, features: int = 8) -> ImageGaussian:
    """A model whose every frame decodes to ``mean`` and ``std`` ``[J, 2]`` exactly (zero weights,
    the head's bias set): the exact answer the filters can be checked against."""
    torch.manual_seed(0)
    enc = ImageEncoder(size, features, channels=(4, 4, 4, 4, 4))
    J = mean.shape[0]
    bias = torch.cat([mean.reshape(-1), torch.log(torch.expm1(std.reshape(-1) - 1e-3))])
    layers = [{"weight_loc": torch.zeros(4 * J, features), "weight_scale": torch.zeros(4 * J, features),
               "bias_loc": bias, "bias_scale": torch.zeros(4 * J)}]
    big = torch.full((features,), 1e9)
    return ImageGaussian(enc, layers, 0.0, torch.zeros(2 * J), torch.ones(2 * J), -big, big, passes=3)


def bar_images(n: int, size: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Images with a blue vertical and a red horizontal bar: the shape's amplitude is the blue
    bar's column, the offset the red bar's row (plus noise of 0.02)."""
    cols = torch.randint(2, size - 3, (n,), generator=generator)
    rows = torch.randint(2, size - 3, (n,), generator=generator)
    im = torch.zeros(n, size, size, 3, dtype=torch.uint8)
    for i in range(n):
        im[i, :, cols[i] : cols[i] + 2, 2] = 255
        im[i, rows[i] : rows[i] + 2, :, 0] = 255
    x = torch.stack([cols.float() / size, rows.float() / size - 0.5], -1)[:, None, :].repeat(1, 2, 1)
    return im, x + 0.02 * torch.randn(x.shape, generator=generator)


def test_the_encoder_names_a_wrong_image_size():
    enc = ImageEncoder(64, 16)
    with pytest.raises(ValueError, match=r"\[64, 64, 3\] images"):
        enc(torch.zeros(1, 32, 32, 3, dtype=torch.uint8))
    with pytest.raises(ValueError, match="multiple of 32"):
        ImageEncoder(100)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_dropout_form_is_the_average_over_masked_networks(seed):
    """Masking a layer's weight columns is dropout on its input: the moments equal those of the
    ``passes`` networks run one by one with the masks applied to the activations."""
    g = torch.Generator().manual_seed(seed)
    p = float(0.05 + 0.4 * torch.rand(1, generator=g))
    enc = ImageEncoder(32, 12, channels=(4, 4, 4, 4, 4))
    d0 = ImageGaussian.untrained(enc, joints=3, hidden=(10, 7), passes=5, p=p)
    r_loc, r_scale = torch.randn(6, generator=g), 0.1 + torch.rand(6, generator=g)
    d = ImageGaussian(enc, d0.layers, p, r_loc, r_scale, d0.feature_low, d0.feature_high, passes=5, seed=seed)
    image = (255 * torch.rand(32, 32, 3, generator=g)).to(torch.uint8)
    feats = d.features(image[None])[0]
    gen = torch.Generator().manual_seed(seed)  # the masks in the order __post_init__ draws them
    masks = []
    for layer in d.layers:
        torch.randn((5, *layer["weight_loc"].shape), generator=gen)
        torch.randn((5, *layer["bias_loc"].shape), generator=gen)
        masks.append(torch.bernoulli(torch.full((5, 1, layer["weight_loc"].shape[1]), 1.0 - p), generator=gen)[:, 0])
    means, stds = [], []
    for t in range(5):
        h = feats
        for i, layer in enumerate(d.layers):
            h = layer["weight_loc"] @ (h * masks[i][t] / (1 - p)) + layer["bias_loc"]
            if i < len(d.layers) - 1:
                h = torch.relu(h)
        means.append(r_loc + r_scale * h[:6])
        stds.append(r_scale * (torch.nn.functional.softplus(h[6:]) + 1e-3))
    m, s = torch.stack(means), torch.stack(stds)
    want_mean, want_std = m.mean(0), ((s * s).mean(0) + m.var(0, unbiased=False)).sqrt()
    got_mean, got_std = d.moments(image)
    torch.testing.assert_close(got_mean.reshape(-1), want_mean, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(got_std.reshape(-1), want_std, atol=1e-5, rtol=1e-5)


def test_the_pyro_form_draws_weights_from_the_guide():
    enc = ImageEncoder(32, 6, channels=(4, 4, 4, 4, 4))
    loc, scale = torch.randn(8, 6), 0.1 + torch.rand(8, 6)
    layers = [{"weight_loc": loc, "weight_scale": scale, "bias_loc": torch.zeros(8), "bias_scale": torch.zeros(8)}]
    d = ImageGaussian(enc, layers, 0.0, torch.zeros(4), torch.ones(4), -torch.ones(6), torch.ones(6), passes=4000)
    w = d._sets[0][0]
    n = w.shape[0]
    assert float(((w.mean(0) - loc) / (scale / n**0.5)).abs().max()) < 4.5  # standard errors of the mean
    assert float(((w.std(0) - scale) / (scale / (2 * n) ** 0.5)).abs().max()) < 4.5


def test_the_same_seed_gives_the_same_moments_and_another_seed_others():
    enc = ImageEncoder(32, 8, channels=(4, 4, 4, 4, 4))
    base = ImageGaussian.untrained(enc, joints=2, hidden=(8,), passes=6, p=0.3)
    image = torch.full((32, 32, 3), 40, dtype=torch.uint8)

    def again(seed):
        return ImageGaussian(enc, base.layers, 0.3, base.r_loc, base.r_scale, base.feature_low, base.feature_high, 6, seed)

    torch.testing.assert_close(again(3).moments(image), again(3).moments(image))
    assert not torch.allclose(again(3).moments(image)[1], again(4).moments(image)[1])


@pytest.fixture
def one_thread():
    """Training on one core (two intra-op threads beside another busy process thrash)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.mark.parametrize("variant", ["dropout", "pyro"])
def test_training_reads_the_shape_off_the_image(variant, one_thread):
    """The bars' positions set the shape: the trained model beats the no-image baseline (the
    training shapes' own spread) by more than a nat per sample on held-out images, with
    intervals that cover 80-100 %."""
    g = torch.Generator().manual_seed(0)
    im, x = bar_images(500, 32, g)
    imv, xv = bar_images(200, 32, g)
    res = fit_image(im[:400], x[:400], im[400:], x[400:], variant, hidden=(32, 32), features=32, channels=(4, 8, 8, 8, 8),
                    epochs=25, seed=0, passes=20, lr=3e-3, batch=32)
    s = image_score(res.density, imv, xv)
    spread = x[:400].std(0)
    baseline = float(torch.distributions.Normal(x[:400].mean(0), spread).log_prob(xv).sum(-1).mean())
    assert s["log_lik"] > baseline + 1.0, (s, baseline)
    assert 0.8 < s["coverage_95"] <= 1.0, s
    assert len(res.curve) == 25 and all(math.isfinite(c["val_log_lik"]) for c in res.curve)


def test_bad_training_data_are_named():
    im = torch.zeros(10, 32, 32, 3, dtype=torch.uint8)
    x = torch.zeros(10, 2, 2)
    with pytest.raises(ValueError, match="uint8"):
        fit_image(im.float(), x, im, x)
    with pytest.raises(ValueError, match="one per image"):
        fit_image(im, x[:5], im, x)
    with pytest.raises(ValueError, match="non-finite"):
        fit_image(im, x.clone().fill_(float("nan")), im, x)
    with pytest.raises(ValueError, match="variant"):
        fit_image(im, x, im, x, "mcmc")


def test_storage_roundtrips_and_never_unpickles(tmp_path):
    enc = ImageEncoder(32, 8, channels=(4, 4, 4, 4, 4))
    d = ImageGaussian.untrained(enc, joints=2, hidden=(8, 8), passes=5, p=0.2)
    d.manifest = {"name": "mine", "image": "lidar"}
    save_image_density(tmp_path / "m", d)
    back = load_image_density(tmp_path / "m")
    image = torch.full((32, 32, 3), 90, dtype=torch.uint8)
    torch.testing.assert_close(back.moments(image), d.moments(image))
    assert back.name == "mine"
    import pickle

    class Evil:
        def __reduce__(self):
            return (print, ("unpickled!",))

    (tmp_path / "m" / "image-model.pt").write_bytes(pickle.dumps({"r_loc": Evil()}, protocol=2))
    with pytest.raises(DensityFileError, match="not an image model"):
        load_image_density(tmp_path / "m")
    (tmp_path / "m" / "image-model.pt").unlink()
    with pytest.raises(DensityFileError, match="missing image-model.pt"):
        load_image_density(tmp_path / "m")


def test_the_factor_favours_the_decoded_shape_and_ignores_a_flagged_frame():
    mean, std = torch.tensor([[0.5, 0.1], [0.4, -0.1]]), torch.full((2, 2), 0.05)
    obs = ImageObservation(constant_density(mean, std))
    image = torch.zeros(32, 32, 3)
    x = torch.stack([mean, mean + 0.2])  # particle 0 at the decoded shape, particle 1 away from it
    lp = obs.log_prob(image, x)
    want = torch.distributions.Normal(mean, std).log_prob(x).sum((-1, -2))
    torch.testing.assert_close(lp, want)
    assert float(lp[0] - lp[1]) > 10
    torch.testing.assert_close(obs.link_log_prob(image, x.transpose(0, 1)), obs.log_prob(image, x, event_dims=1).T)
    d = obs.density
    d.feature_low, d.feature_high = torch.full_like(d.feature_low, 5.0), torch.full_like(d.feature_high, 6.0)
    assert OUT_OF_RANGE_SHARE < 1.0
    assert torch.equal(obs.log_prob(image, x), torch.zeros(2))
    assert d.stats == {"evaluations": 4, "out_of_range": 1} and d.out_of_range_fraction() == pytest.approx(1 / 4)
    with pytest.raises(ValueError, match="decodes 2 links"):
        obs.log_prob(image, torch.zeros(4, 3, 2))
    with pytest.raises(ValueError, match="ImageGaussian"):
        ImageObservation(None)


def test_the_observation_weight_tempers_the_likelihood():
    mean, std = torch.tensor([[0.5, 0.1], [0.4, -0.1]]), torch.full((2, 2), 0.05)
    d = constant_density(mean, std)
    x = 0.3 + 0.1 * torch.randn(6, 2, 2, generator=torch.Generator().manual_seed(3))
    full = ImageObservation(d).log_prob(torch.zeros(32, 32, 3), x)
    w = float(torch.rand(1, generator=torch.Generator().manual_seed(4)))
    torch.testing.assert_close(ImageObservation(d, observation_weight=w).log_prob(torch.zeros(32, 32, 3), x), w * full)
    with pytest.raises(ValueError, match="observation_weight"):
        ImageObservation(d, observation_weight=-1.0)
