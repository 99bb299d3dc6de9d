"""Collecting data, fitting a density, attaching it to the controllers (a tiny one, trained in CI)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from models.learned import DensityFileError, load_density
from models.zoo import controller_model
from pgm_snake.cli import main
from pgm_snake.controllers import ControllerError, make_controller
from pgm_snake.density_data import DataError, collect, density_pairs, is_training_scene, load_trials
from pgm_snake.experiments import RunSpec, run_in_simulation
from pgm_snake.learned_densities import THESIS_SET, attach_learned, fit_density, load_density_set

TINY = dict(hidden=(16, 16), epochs=2, passes=5, grid=8, progress=False)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "train-2"
    collect("train-2", 3, out, seconds=3.0, progress=False)
    return out


@pytest.fixture(scope="module")
def densities(data, tmp_path_factory):
    root = tmp_path_factory.mktemp("densities")
    fit_density("observation", data, root / "observation", "dropout", rates=(0.1,), **TINY)
    fit_density("inter-link", data, root / "inter-link", "pyro", **TINY)
    return root


def test_collect_writes_trials_and_a_manifest(data):
    m = json.loads((data / "manifest.json").read_text())
    assert m["complete"] and m["scene"] == "train-2" and [t["seed"] for t in m["trials"]] == [0, 1, 2]
    trials = list(load_trials(data))
    assert len(trials) == 3
    t = trials[0]
    T = len(t["time"])
    assert t["commanded"].shape == (T, 8, 2) and t["observed"].shape == (T, 8, 2) and t["link_poses"].shape == (T, 9, 3)
    assert t["obstacle_gap"].shape == (T, 9) and np.isfinite(t["obstacle_gap"][-1]).all()  # train-2 has obstacles
    assert T == m["trials"][0]["updates"] and abs(np.diff(t["time"]).mean() - 0.1) < 0.01


def test_collect_hands_each_filter_the_plain_settings_it_takes_and_resumes_an_older_manifest(tmp_path):
    """PFC has no MNSF: the MNSF's settings go to DecBC only. A manifest written before a setting
    existed (here: no propagation_ratio) resumes as the plain settings' value."""
    from pgm_snake.controllers.bayesian import BAYESIAN_ONLY_SETTINGS, PLAIN_SETTINGS

    m = collect("train-2", 1, tmp_path / "pfc", controller="pfc", seconds=1.0, progress=False, particles=50)
    assert m["controller_settings"] == {k: v for k, v in PLAIN_SETTINGS.items() if k not in BAYESIAN_ONLY_SETTINGS}
    m = collect("train-2", 1, tmp_path / "decbc", controller="decbc", seconds=1.0, progress=False, particles=30)
    assert m["controller_settings"]["propagation_ratio"] == "density"
    man = tmp_path / "decbc" / "manifest.json"
    old = json.loads(man.read_text())
    del old["controller_settings"]["propagation_ratio"]
    man.write_text(json.dumps(old))
    again = collect("train-2", 2, tmp_path / "decbc", controller="decbc", seconds=1.0, progress=False, particles=30)
    assert [t["seed"] for t in again["trials"]] == [0, 1]


def test_pairs_per_kind(data):
    t = next(load_trials(data))
    ok = int(np.isfinite(t["observed"]).all(axis=(1, 2)).sum())
    x, y = density_pairs(t, "observation")
    assert x.shape == y.shape == (ok * 8, 2)
    x, y = density_pairs(t, "inter-link")
    assert x.shape == (2 * ok * 7, 2)
    np.testing.assert_array_equal(x[: ok * 7], y[ok * 7 :])  # both directions
    with pytest.raises(DataError, match="not 'image'"):
        density_pairs(t, "image")


def test_the_exploration_perturbs_the_executed_shapes(tmp_path):
    a = collect("train-2", 1, tmp_path / "a", seconds=2.0, progress=False, explore=0.0)
    b = collect("train-2", 1, tmp_path / "b", seconds=2.0, progress=False, explore=0.3)
    ta, tb = next(load_trials(tmp_path / "a")), next(load_trials(tmp_path / "b"))
    assert a["explore"] == 0.0 and b["explore"] == 0.3
    assert np.std(ta["commanded"][:, :, 1]) < np.std(tb["commanded"][:, :, 1])


def test_collect_resumes_and_refuses_other_scenes(tmp_path):
    collect("train-1", 1, tmp_path / "d", seconds=1.0, progress=False)
    first = (tmp_path / "d" / "trial-000.npz").stat().st_mtime_ns
    m = collect("train-1", 2, tmp_path / "d", seconds=1.0, progress=False)
    assert [t["seed"] for t in m["trials"]] == [0, 1]
    assert (tmp_path / "d" / "trial-000.npz").stat().st_mtime_ns == first  # kept, not redone
    with pytest.raises(DataError, match="another collection"):
        collect("train-2", 2, tmp_path / "d", seconds=1.0, progress=False)
    with pytest.raises(DataError, match="not a training scene"):
        collect("peg-array", 1, tmp_path / "e", progress=False)
    assert is_training_scene("train-coach") and not is_training_scene("random")


def test_fit_writes_a_complete_density_with_its_scores(densities):
    for kind, variant in (("observation", "dropout"), ("inter-link", "pyro")):
        folder = densities / kind
        names = {p.name for p in folder.iterdir()}
        assert {"manifest.json", "moments.pt", "network.pt", "curve.csv", "learning_curve.png", "calibration.png"} <= names
        m = json.loads((folder / "manifest.json").read_text())
        assert m["kind"] == kind and m["variant"] == variant and m["data"]["split"]["test"] == [2]
        for who in ("learned", "analytic"):
            assert np.isfinite(m["scores"][who]["log_lik"]) and 0.0 <= m["scores"][who]["coverage_95"] <= 1.0
        # the network's weights are tensors only
        state = torch.load(folder / "network.pt", weights_only=True)
        assert state and all(isinstance(v, torch.Tensor) for v in state.values())
        assert load_density(folder).table.size == (8, 8)


def test_fit_refuses_too_little_data(tmp_path, data):
    collect("train-2", 2, tmp_path / "two", seconds=1.0, progress=False)
    with pytest.raises(DataError, match="at least 3 collected trials"):
        fit_density("observation", tmp_path / "two", tmp_path / "o", **TINY)
    with pytest.raises(DataError, match="no collected data"):
        fit_density("observation", tmp_path, tmp_path / "o", **TINY)


def test_attach_replaces_what_each_model_has(densities):
    s = load_density_set(densities)
    assert set(s) == {"observation", "inter-link"}
    m, done = attach_learned(controller_model("disbc", 8), s)
    assert len(done) == 2 and any("--" in d for d in done)
    m, done = attach_learned(controller_model("cenbc", 8), s)
    assert done == ["Q[t] | X[t]: learned observation-dropout"]  # CenBC has no lines
    with pytest.raises(DensityFileError, match="no factor for the learned"):
        attach_learned(controller_model("cenbc", 8), {"inter-link": s["inter-link"]})


@pytest.mark.parametrize("name", ["disbc", "decbc"])
def test_controllers_run_with_learned_densities_and_record_them(densities, name):
    m = run_in_simulation(RunSpec(name, "peg-array", seconds=1.0, settings={"densities": str(densities)}))
    assert 0.0 <= m["learned_observation_out_of_range"] <= 1.0
    assert ("learned_inter-link_out_of_range" in m) == (name == "disbc")
    assert set(make_controller(name, densities=str(densities)).learned) == {"observation", "inter-link"}


def test_the_shipped_thesis_set_loads_and_a_bad_name_is_refused():
    s = load_density_set("thesis")
    assert set(s) == {"observation", "inter-link"}
    assert sum(p.stat().st_size for p in THESIS_SET.rglob("*") if p.is_file()) < 600_000
    for d in s.values():
        assert d.manifest["scores"]["learned"]["log_lik"] >= d.manifest["scores"]["analytic"]["log_lik"]
    with pytest.raises(ControllerError, match="no learned densities at"):
        make_controller("disbc", densities="no/such/folder")


def test_the_shipped_image_set_loads_and_beats_its_stand_in():
    from pgm_snake.learned_densities import SHIPPED_SETS

    s = load_density_set("thesis-image")
    assert set(s) == {"image-observation", "inter-link"}
    assert sum(p.stat().st_size for p in SHIPPED_SETS["thesis-image"].rglob("*") if p.is_file()) < 600_000
    scores = s["image-observation"].manifest["scores"]
    assert scores["learned"]["log_lik"] >= max(scores["analytic"]["log_lik"], scores["no_image"]["log_lik"])
    assert 0.90 <= scores["learned"]["coverage_95"] <= 0.99


def test_cli_collect_and_fit_density(tmp_path, capsys):
    assert main(["collect", "--scene", "train-1", "--trials", "3", "--seconds", "1.5", "--out", str(tmp_path / "d"),
                 "--no-progress"]) == 0
    assert main(["fit-density", "observation", "--data", str(tmp_path / "d"), "--out", str(tmp_path / "o"), "--hidden", "8",
                 "--epochs", "1", "--no-progress"]) == 0
    assert "held-out log-likelihood" in capsys.readouterr().out
    assert main(["collect", "--scene", "peg-array", "--trials", "1", "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "not a training scene" in capsys.readouterr().err
    assert main(["run", "--controller", "disbc", "--densities", str(tmp_path / "none"), "--out", str(tmp_path / "r")]) == 2
    assert "no learned densities" in capsys.readouterr().err


@pytest.mark.parametrize("per_link", [False, True])
def test_the_coach_compiles_with_learned_densities(per_link):
    from pgm_snake.controllers import BayesianSettings, CoachController
    from pgm_snake.loop import run_loop
    from robots.sim import SnakeSim

    coach = CoachController(1.0, BayesianSettings(particles=32, densities="thesis"), per_link=per_link)
    sim = SnakeSim("acm-r5", "train-coach", seed=0)
    try:
        run_loop(sim, coach, 1.5, reset_seed=0)  # the first fitted shape comes after half a gait period
        lines = coach.filter.factors
        assert any("learned" in line for line in lines), lines
        assert set(coach.attached) == ({"observation", "inter-link"} if per_link else {"observation"})
        assert coach.learned["observation"].stats["evaluations"] > 0
    finally:
        coach.close()
        sim.close()


# ------------------------------------------------------------------ the image observation model (4.2.4)
TINY_IMAGE = dict(hidden=(16, 16), features=16, channels=(4, 4, 4, 4, 4), epochs=1, passes=3, progress=False)


@pytest.fixture(scope="module")
def image_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("images") / "train-2"
    collect("train-2", 3, out, seconds=2.0, progress=False, images=("lidar",))
    return out


@pytest.fixture(scope="module")
def image_set(image_data, tmp_path_factory):
    root = tmp_path_factory.mktemp("image-set")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        fit_density("image-observation", image_data, root / "image-observation", "dropout", **TINY_IMAGE)
    finally:
        torch.set_num_threads(threads)
    return root


def test_collect_records_the_lidar_images(image_data):
    from pgm_snake.density_data import image_pairs

    manifest = json.loads((image_data / "manifest.json").read_text())
    assert manifest["images"] == ["lidar"] and "image_lidar" in manifest["fields"]
    t = next(load_trials(image_data))
    im, x = image_pairs(t)
    assert im.dtype == np.uint8 and im.shape[1:] == (128, 128, 3) and x.shape == (len(im), 8, 2)
    assert (im[..., 2] > 0).sum(axis=(1, 2)).min() >= 5  # the robot's link centres are drawn in blue
    with pytest.raises(DataError, match="no camera images"):
        image_pairs(t, "camera")
    with pytest.raises(DataError, match="unknown image 'sonar'"):
        collect("train-2", 1, image_data.parent / "x", progress=False, images=("sonar",))


def test_fit_image_observation_writes_its_scores_beside_the_stand_ins(image_set, data, tmp_path):
    folder = image_set / "image-observation"
    m = json.loads((folder / "manifest.json").read_text())
    assert {p.name for p in folder.iterdir()} >= {"manifest.json", "image-model.pt", "curve.csv", "learning_curve.png",
                                                  "calibration.png"}
    assert m["kind"] == "image-observation" and m["image"] == "lidar"
    assert set(m["scores"]) >= {"learned", "analytic", "no_image", "learned_where_fitted", "test_inside_range_fraction"}
    with pytest.raises(DataError, match="holds no lidar images"):
        fit_density("image-observation", data, tmp_path / "o", **TINY_IMAGE)


def test_controllers_run_on_the_image_observation_model(image_set, densities, tmp_path):
    import shutil

    from pgm_snake.loop import run_loop
    from robots.sim import SnakeSim

    for name in ("decbc", "disbc"):
        m = run_in_simulation(RunSpec(name, "peg-array", seconds=1.0, settings={"densities": str(image_set)}))
        assert 0.0 <= m["learned_image-observation_out_of_range"] <= 1.0
    ctl = make_controller("cenbc", densities=str(image_set), particles=32)
    assert ctl.sensor_images == ("lidar",)
    sim = SnakeSim("acm-r5", "peg-array", seed=0)  # made without the images the model reads
    try:
        with pytest.raises(ControllerError, match="reads the lidar images"):
            run_loop(sim, ctl, 0.5, reset_seed=0)
    finally:
        sim.close()
    assert any("image model" in line or "learned image-observation" in line for line in ctl.filter.factors), ctl.filter.factors
    both = tmp_path / "both"
    shutil.copytree(image_set / "image-observation", both / "image-observation")
    shutil.copytree(densities / "observation", both / "observation")
    with pytest.raises(DensityFileError, match="not both"):
        load_density_set(both)


def test_collections_of_several_scenes_pool_with_each_split_on_its_own(data, tmp_path):
    from pgm_snake.density_data import Pooled

    other = tmp_path / "train-1"
    collect("train-1", 3, other, seconds=2.0, progress=False)
    pool = Pooled([data, other])
    assert pool.train == [(0, 0), (1, 0)] and pool.validation == [(0, 1), (1, 1)] and pool.test == [(0, 2), (1, 2)]
    m = fit_density("observation", [data, other], tmp_path / "o", "dropout", rates=(0.1,), **TINY)
    assert m["data"]["scene"] == "train-2+train-1" and m["data"]["split"]["test"] == ["0:2", "1:2"]
    single = Pooled(data).record({})
    assert single["split"]["test"] == [2] and single["folder"] == str(data)
    collect("train-1", 1, tmp_path / "jaw", robot="jaw-i", seconds=0.5, progress=False)
    with pytest.raises(DataError, match="different robots"):
        Pooled([data, tmp_path / "jaw"])


# ------------------------------------------------------------------ the learned object-link stimulus (4.15)
@pytest.fixture(scope="module")
def peg_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("pegs") / "train-pegs"
    collect("train-pegs", 5, out, seconds=5.0, progress=False)
    return out


@pytest.fixture(scope="module")
def stimulus_set(peg_data, tmp_path_factory):
    root = tmp_path_factory.mktemp("stimulus")
    fit_density("object-link", peg_data, root / "object-link", "dropout", rates=(0.1,), **TINY)
    return root


def test_collect_records_each_link_s_contacts_and_the_stimulus_pairs(peg_data):
    from pgm_snake.density_data import STIMULUS_RANGE, stimulus_pairs

    trials = list(load_trials(peg_data))
    t = trials[0]
    T = len(t["time"])
    assert t["link_contact"].shape == (T, 9) and t["link_contact"].dtype == bool
    assert any(tr["link_contact"].any() for tr in trials)  # the robot touches the pegs
    x, y = stimulus_pairs(t)
    near = t["obstacle_gap"][:-1] <= STIMULUS_RANGE
    assert x.shape == (int(near.sum()), 2) and y.shape == (int(near.sum()), 1)
    np.testing.assert_array_equal(y[:, 0], t["link_contact"][1:][near])  # the label: a contact before the next update
    np.testing.assert_allclose(x[:, 0], t["obstacle_bearing"][:-1][near])
    np.testing.assert_allclose(x[:, 1], t["obstacle_gap"][:-1][near])
    assert np.array_equal(density_pairs(t, "object-link")[1], y)
    with pytest.raises(DataError, match="collect them again"):
        stimulus_pairs({k: v for k, v in t.items() if k != "link_contact"})


def test_fit_object_link_writes_the_stimulus_with_its_scores(stimulus_set):
    from models.learned import LearnedStimulus

    d = load_density(stimulus_set / "object-link")
    assert isinstance(d, LearnedStimulus) and d.kind == "object-link"
    m = d.manifest
    assert set(m["scores"]) >= {"learned", "analytic", "base_rate"} and m["architecture"]["hidden"] == [16, 16]
    assert d.table.low[0] == pytest.approx(-np.pi) and d.table.high[0] == pytest.approx(np.pi)
    for name in ("moments.pt", "network.pt", "curve.csv", "learning_curve.png", "calibration.png", "stimulus.png"):
        assert (stimulus_set / "object-link" / name).is_file()
    s = load_density_set(stimulus_set)
    model, done = attach_learned(controller_model("decbc", 8), s)
    assert done == ["O[t+1] | X[t+1], X[t]: learned object-link-dropout"]
    inp = [f.density for f in model.factors if f.kind == "density" and getattr(f.density, "stimulus", None) is not None]
    assert len(inp) == 1 and inp[0].stimulus is s["object-link"]


@pytest.mark.parametrize("name", ["cenbc", "decbc", "disbc"])
def test_controllers_run_with_the_learned_stimulus_and_count_its_evaluations(stimulus_set, name):
    m = run_in_simulation(RunSpec(name, "peg-array", seconds=2.0,
                                  settings={"densities": str(stimulus_set), "near": "predicted", "stimulus_link": "nearest"}))
    assert 0.0 <= m["learned_object-link_out_of_range"] <= 1.0
    ctl = make_controller(name, densities=str(stimulus_set))
    assert set(ctl.learned) == {"object-link"}


def test_a_bad_stimulus_link_is_refused():
    with pytest.raises(ControllerError, match="stimulus_link"):
        make_controller("decbc", stimulus_link="middle")


def test_the_increment_pairs_and_the_mnsf_kinds_fit_and_attach(peg_data, tmp_path):
    from pgm_snake.density_data import PROPAGATION_REACH, increment_pairs

    t = next(load_trials(peg_data))
    v = np.diff(t["commanded"], axis=0)
    x, y = increment_pairs(t)
    assert x.shape == y.shape == ((len(t["time"]) - 1) * 7, 2)
    np.testing.assert_array_equal(x[:7], v[0, :-1])  # joint l's increment, then joint l+1's
    np.testing.assert_array_equal(y[:7], v[0, 1:])
    xn, _ = increment_pairs(t, near_only=True)
    assert len(xn) == int((t["obstacle_gap"][:-1, 2:] <= PROPAGATION_REACH).sum()) < len(x)
    for kind in ("link-constraint", "stimulus-propagation"):
        m = fit_density(kind, peg_data, tmp_path / kind, "dropout", rates=(0.1,), **TINY)
        assert m["kind"] == kind and set(m["scores"]) >= {"learned", "analytic"}
    s = load_density_set(tmp_path)
    assert set(s) == {"link-constraint", "stimulus-propagation"}
    model, done = attach_learned(controller_model("decbc", 8), s)
    inp = [f.density for f in model.factors if f.kind == "density" and getattr(f.density, "constraint", None) is not None][0]
    assert inp.constraint is s["link-constraint"] and inp.propagation is s["stimulus-propagation"] and len(done) == 2
    r = run_in_simulation(RunSpec("decbc", "peg-array", seconds=2.0, settings={"densities": str(tmp_path)}))
    assert 0.0 <= r["learned_link-constraint_out_of_range"] <= 1.0


@pytest.mark.parametrize("per_link", [False, True])
def test_the_coach_s_interaction_function_takes_the_learned_stimulus(per_link):
    """The coach's interaction function (6.2.2, 7.2.2) is the snake input density: the shipped
    stimulus replaces its (3.14) kernel, in CCRL's and DCRL's coach alike."""
    from pgm_snake.controllers import BayesianSettings, CoachController
    from pgm_snake.loop import run_loop
    from robots.sim import SnakeSim

    coach = CoachController(1.0, BayesianSettings(particles=32, densities="thesis-stimulus", near="predicted"), per_link=per_link)
    sim = SnakeSim("acm-r5", "train-coach", seed=0)
    try:
        run_loop(sim, coach, 3.0, reset_seed=0)
        assert any("object-link stimulus" in line for line in coach.filter.factors), coach.filter.factors
        assert set(coach.attached) == {"object-link"}
        assert coach.learned["object-link"].stats["evaluations"] > 0
    finally:
        coach.close()
        sim.close()


def test_the_shipped_stimulus_and_mnsf_sets_load_and_beat_their_stand_ins():
    from pgm_snake.learned_densities import SHIPPED_SETS

    assert set(load_density_set("thesis-stimulus")) == {"object-link"}
    s = load_density_set("thesis-mnsf")
    assert set(s) == {"object-link", "link-constraint", "stimulus-propagation"}
    for kind, d in s.items():
        scores = d.manifest["scores"]
        assert scores["learned"]["log_lik"] > scores["analytic"]["log_lik"], kind
        assert d.manifest["data"]["scene"] == "train-2+train-pegs+train-1" and d.manifest["data"]["robot"] == "acm-r5"
    assert s["object-link"].manifest["scores"]["learned"]["log_lik"] > s["object-link"].manifest["scores"]["base_rate"]["log_lik"]
    for name in ("thesis-stimulus", "thesis-mnsf"):
        assert sum(p.stat().st_size for p in SHIPPED_SETS[name].rglob("*") if p.is_file()) < 600_000
    model, done = attach_learned(controller_model("decbc", 8), s)
    assert len(done) == 3
