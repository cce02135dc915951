"""One place per method: ``wldm.methods.build`` from a method YAML composed with a suite's experiment."""

from types import SimpleNamespace

import pytest
import torch
from omegaconf import OmegaConf

from wldm import methods
from wldm.config import CONFIG_DIR, load_config
from wldm.data import ActionKMeans
from wldm.methods import LOSSES, build, build_loss, loss_hyperparameters, register_loss
from wldm.objectives import VideoBCLoss, ViPLoss, WLDMLoss

METHODS = sorted(p.stem for p in (CONFIG_DIR / "method").glob("*.yaml"))
SMALL = ["model.hidden=16", "model.layers=1", "model.heads=2"]


def shapes() -> SimpleNamespace:
    """A dataset's shapes, k-means and training statistics (Meta-World standardises its observations)."""
    torch.manual_seed(0)
    observations = torch.randn(100, 20) * torch.rand(20)  # [steps, obs_dim]
    train = SimpleNamespace(observation_statistics=lambda: (observations.mean(0), observations.std(0)))
    return SimpleNamespace(obs_dim=20, act_dim=4, kmeans=ActionKMeans(torch.rand(8, 4) * 2 - 1), meta={}, train=train)


def test_hyperparameters_are_the_keyword_arguments_of_the_loss_and_of_those_it_passes_them_to():
    bc = ["focal_gamma", "offset_loss_scale", "positions"]
    assert loss_hyperparameters(VideoBCLoss) == bc
    assert loss_hyperparameters(WLDMLoss) == ["alpha1", "alpha2", "mi_minus", "mi_plus", "kl_reduction", "ib_positions", *bc]
    assert loss_hyperparameters(ViPLoss) == ["contrastive_weight", "temperature", "keep", *bc]


@pytest.mark.parametrize("suite", ["mw", "kitchen"])
@pytest.mark.parametrize("method", METHODS)
def test_every_method_builds_in_every_suite_with_each_hyperparameter_from_its_config(suite, method):
    cfg = load_config("train", [f"experiment={suite}", f"method={method}", *SMALL])
    parts, loss = build(cfg, shapes())
    assert isinstance(loss, LOSSES[cfg.method.loss]) and parts.config.backbone == cfg.method.backbone
    assert loss.focal_gamma == cfg.method.focal_gamma and loss.offset_loss_scale == cfg.method.offset_loss_scale
    assert loss.positions == cfg.method.positions
    if isinstance(loss, WLDMLoss):
        alphas = {"mw": (0.0, 1e-3, 10.0), "kitchen": (1.6667e-4, 1.6667e-4, 1e-1)}[suite]  # epoch 0, epoch 10, alpha2
        assert loss.alpha1 == alphas[0] and loss.alpha2 == alphas[2]
        loss.set_epoch(10)
        assert loss.alpha1 == alphas[1]
        assert (loss.mi_minus, loss.mi_plus) == (cfg.method.mi_minus, cfg.method.mi_plus)


def test_a_hyperparameter_set_in_the_config_reaches_the_loss_and_one_missing_is_named():
    cfg = load_config("train", ["experiment=mw", "method=vip", *SMALL, "method.keep=0.3", "method.temperature=0.2",
                                "method.contrastive_weight=0.5", "method.positions=last"])
    _, loss = build(cfg, shapes())
    assert (loss.keep, loss.temperature, loss.contrastive_weight, loss.positions) == (0.3, 0.2, 0.5, "last")
    cfg = load_config("train", ["experiment=kitchen", "method=wldm", *SMALL, "method.alpha2=0.5",
                                "method.ib_positions=all"])
    parts, loss = build(cfg, shapes())
    assert loss.alpha2 == 0.5 and loss.ib_positions == "all"  # the override wins over the suite's alpha2
    method = OmegaConf.to_container(cfg.method, resolve=True)
    del method["ib_positions"]
    with pytest.raises(ValueError, match=r"method 'wldm' sets no \['ib_positions'\] of its loss WLDMLoss"):
        build_loss(OmegaConf.create(method), parts)
    with pytest.raises(ValueError, match=r"unknown loss 'dpo'; expected one of \['bc', 'vip', 'wldm'\]"):
        build_loss(OmegaConf.create(method | {"loss": "dpo"}), parts)


def test_a_suite_composes_with_any_method_and_the_ib_weights_are_the_suites():
    mw = load_config("train", ["experiment=mw", "method=vbet"])
    kitchen = load_config("train", ["experiment=kitchen", "method=wldm_vima"])
    assert (mw.epochs, mw.dataset, mw.env.suite, mw.model.hidden) == (30, "data/mw", "metaworld", 120)
    assert (kitchen.epochs, kitchen.dataset, kitchen.env.suite, kitchen.model.hidden) == (10, "data/kitchen", "kitchen", 60)
    assert kitchen.method.backbone == "vima" and (kitchen.method.alpha1, kitchen.method.alpha2) == (1.6667e-4, 1e-1)
    assert OmegaConf.to_container(load_config("train", ["method=wldm_no_mi_plus"]).method.alpha1) == {
        "kind": "delayed", "value": 1e-3, "start": 10}  # Meta-World's, the default experiment
    assert not (CONFIG_DIR / "experiment" / "mw").exists()  # one file per suite, not per (suite, method)


def test_a_method_config_is_typed_and_what_it_cannot_mean_is_refused():
    from wldm.methods import MethodSpec

    cfg = load_config("train", ["experiment=kitchen", "method=wldm_state_prior"])
    spec = MethodSpec.from_config(cfg.method)
    assert (spec.backbone, spec.loss, spec.prior, spec.mi_minus, spec.mi_plus) == ("gpt", "wldm", "state_only", True, True)
    assert spec.loss_kwargs["alpha2"] == 0.1 and set(spec.loss_kwargs) == set(loss_hyperparameters(WLDMLoss))
    method = OmegaConf.to_container(cfg.method, resolve=True)
    with pytest.raises(ValueError, match=r"\['alpah1'\] are neither fields of a method .* nor hyper-parameters of "
                                         r"its loss WLDMLoss"):
        MethodSpec.from_config(method | {"alpah1": 0.1})  # a typo is not silently ignored
    with pytest.raises(ValueError, match=r"'mi_plus' must be true or false, got 'yes'"):
        MethodSpec.from_config(method | {"mi_plus": "yes"})
    with pytest.raises(ValueError, match=r"prior must be one of \['video', 'state_only'\] or null, got 'pixels'"):
        MethodSpec.from_config(method | {"prior": "pixels"})
    with pytest.raises(ValueError, match=r"unknown backbone 'gtp'; registered: \[.*'gpt'.*imports="):
        MethodSpec.from_config(method | {"backbone": "gtp"})


def test_a_trunks_own_arguments_come_from_the_method_config_and_dt_can_hide_past_actions():
    """``method.trunk.action_dropout=1`` reaches the dt trunk: in training its features no longer depend on the
    past actions (each hidden), in evaluation they do."""
    cfg = load_config("train", ["experiment=mw", "method=vdt", *SMALL, "method.trunk.action_dropout=1.0",
                                "model.dropout=0.0"])
    parts, _ = build(cfg, shapes())
    encoder = parts.encoder.module
    assert encoder.trunk.action_dropout == 1.0 and parts.config.trunk_kwargs == {"action_dropout": 1.0, "action_noise": 0.0,
                                                                                   "history_dropout": 0.5}  # Meta-World's
    torch.manual_seed(1)
    obs, mask = torch.randn(3, 5, 20), torch.ones(3, 5, dtype=torch.bool)
    video, video_mask = torch.randn(3, 16, 20), torch.ones(3, 16, dtype=torch.bool)
    a1, a2 = torch.randn(3, 5, 4), torch.randn(3, 5, 4)
    encoder.train()
    torch.testing.assert_close(encoder(obs, mask, video, video_mask, a1)[0], encoder(obs, mask, video, video_mask, a2)[0])
    encoder.eval()
    assert not torch.allclose(encoder(obs, mask, video, video_mask, a1)[0], encoder(obs, mask, video, video_mask, a2)[0])
    with pytest.raises(ValueError, match="action_dropout must be in"):
        build(load_config("train", ["method=vdt", *SMALL, "method.trunk.action_dropout=2"]), shapes())


@pytest.mark.parametrize("suite", ["mw", "kitchen"])
def test_every_method_on_the_dt_trunk_takes_the_same_past_action_settings_and_can_override_each(suite):
    """V-DT and WL-DM+V-DT read their trunk's settings from one place (``configs/method_parts/past_actions.yaml``):
    the same keys and values on each suite, each settable without ``+``."""
    settings = {}
    for method in ("vdt", "wldm_vdt"):
        cfg = load_config("train", [f"experiment={suite}", f"method={method}"]).method
        settings[method] = (OmegaConf.to_container(cfg.trunk, resolve=True), cfg.offset_loss_scale)
        moved = load_config("train", [f"experiment={suite}", f"method={method}", "method.trunk.action_noise=0.1"])
        assert moved.method.trunk.action_noise == 0.1
    assert settings["vdt"] == settings["wldm_vdt"]
    assert set(settings["vdt"][0]) == {"action_dropout", "action_noise", "history_dropout"}


@pytest.mark.parametrize("method, overrides", [
    ("vdt", ["method.trunk.history_dropout=0.5"]),
    ("vima", ["+method.trunk.actions=true", "+method.trunk.history_dropout=0.5"])])
def test_a_trunk_that_reads_actions_hides_whole_action_histories_of_a_share_of_windows_in_training(method, overrides):
    """``method.trunk.history_dropout`` (V-DT, and VIMA reading actions): a window's features depend on all of
    its past actions or on none; at 0.5 some windows keep their history and some lose all of it; in
    evaluation every window keeps it."""
    cfg = load_config("train", ["experiment=mw", f"method={method}", *SMALL, *overrides, "model.dropout=0.0"])
    parts, _ = build(cfg, shapes())
    encoder = parts.encoder.module
    torch.manual_seed(1)
    B, W = 64, 5
    obs, mask = torch.randn(B, W, 20), torch.ones(B, W, dtype=torch.bool)
    video, video_mask = torch.randn(B, 16, 20), torch.ones(B, 16, dtype=torch.bool)
    a1, a2 = torch.randn(B, W, 4), torch.randn(B, W, 4)
    encoder.train()
    torch.manual_seed(2)
    seen = encoder(obs, mask, video, video_mask, a1)[0]
    torch.manual_seed(2)  # the same windows hidden
    hidden = encoder(obs, mask, video, video_mask, torch.zeros_like(a1))[0]
    torch.manual_seed(2)
    other = encoder(obs, mask, video, video_mask, a2)[0]
    same = (seen - other).abs().amax(dim=(1, 2)) == 0  # [B]: windows whose history was hidden
    assert 0.25 < same.float().mean() < 0.75  # about half of the windows
    torch.testing.assert_close(seen[same], hidden[same])  # hidden as a whole: as if every action were zero
    assert ((seen[~same] - hidden[~same]).abs().amax(dim=(1, 2)) > 0).all()  # the others see theirs
    encoder.eval()
    assert ((encoder(obs, mask, video, video_mask, a1)[0] - encoder(obs, mask, video, video_mask, torch.zeros_like(a1))[0])
            .abs().amax(dim=(1, 2)) > 0).all()
    with pytest.raises(ValueError, match="history_dropout must be in"):
        build(load_config("train", ["method=vdt", *SMALL, "method.trunk.history_dropout=-0.1"]), shapes())
    with pytest.raises(ValueError, match=r"history_dropout=0.5 hides action tokens: it needs actions=true"):
        build(load_config("train", ["method=vima", *SMALL, "+method.trunk.history_dropout=0.5"]), shapes())


def test_dt_blurs_its_past_actions_in_training_only_and_runs_saved_before_the_noise_existed_still_match():
    """``method.trunk.action_noise``: in training the features see the past actions to within Gaussian noise (two
    passes differ, and by more at a larger noise), in evaluation exactly; a run saved before the key existed
    trains what ``action_noise=0`` trains."""
    from omegaconf import OmegaConf

    from wldm.train import config_differences

    torch.manual_seed(2)
    obs, mask = torch.randn(3, 5, 20), torch.ones(3, 5, dtype=torch.bool)
    video, video_mask = torch.randn(3, 16, 20), torch.ones(3, 16, dtype=torch.bool)
    actions = torch.randn(3, 5, 4)
    spread = {}
    for noise in (0.0, 0.1, 1.0):
        cfg = load_config("train", ["experiment=mw", "method=vdt", *SMALL, f"method.trunk.action_noise={noise}",
                                    "method.trunk.history_dropout=0.0",
                                    "model.dropout=0.0"])
        torch.manual_seed(0)
        encoder = build(cfg, shapes())[0].encoder.module
        assert encoder.trunk.action_noise == noise
        encoder.train()
        first, second = (encoder(obs, mask, video, video_mask, actions)[0] for _ in range(2))
        spread[noise] = (first - second).abs().max().item()
        encoder.eval()
        torch.testing.assert_close(encoder(obs, mask, video, video_mask, actions)[0],
                                   encoder(obs, mask, video, video_mask, actions)[0], rtol=0, atol=0)
    assert spread[0.0] == 0.0 < spread[0.1] < spread[1.0]
    # the noise blurs the actions, not their tokens: training sees what evaluation sees of the noisy actions
    encoder.train()
    torch.manual_seed(5)
    trained = encoder(obs, mask, video, video_mask, actions)[0]
    torch.manual_seed(5)
    noisy = actions + 1.0 * torch.randn_like(actions)
    encoder.eval()
    torch.testing.assert_close(trained, encoder(obs, mask, video, video_mask, noisy)[0])
    with pytest.raises(ValueError, match="action_noise must be a standard deviation >= 0, got -0.1"):
        build(load_config("train", ["method=vdt", *SMALL, "method.trunk.action_noise=-0.1"]), shapes())
    today = load_config("train", ["experiment=mw", "method=vdt"])
    saved = OmegaConf.to_container(today, resolve=True)
    del saved["method"]["trunk"]["action_noise"]  # as a run trained before the key existed saved it
    assert not config_differences(saved, today)
    noisy = load_config("train", ["experiment=mw", "method=vdt", "method.trunk.action_noise=0.3"])
    assert set(config_differences(saved, noisy)) == {"method"}


@pytest.fixture
def loss_registry():
    """The loss registry as it was, after the test."""
    saved = dict(LOSSES)
    yield LOSSES
    LOSSES.clear()
    LOSSES.update(saved)


def test_wldms_own_losses_are_registered_as_a_users_are():
    from wldm.objectives import VideoBCLoss, ViPLoss, WLDMLoss
    from wldm.objectives.registry import LOSSES as REGISTRY

    assert REGISTRY is LOSSES and {k: LOSSES[k] for k in ("wldm", "bc", "vip")} == {
        "wldm": WLDMLoss, "bc": VideoBCLoss, "vip": ViPLoss}


def test_a_loss_registered_from_outside_is_built_from_a_method_config_with_its_own_hyperparameters(loss_registry):

    @register_loss("smoothed_bc")
    class SmoothedBC(VideoBCLoss):
        def __init__(self, encoder, action_head, *, smoothing: float, **kwargs) -> None:
            super().__init__(encoder, action_head, **kwargs)
            self.smoothing = smoothing

    base = ["experiment=mw", "method=vbet", *SMALL, "method.loss=smoothed_bc"]
    _, loss = build(load_config("train", [*base, "+method.smoothing=0.1", "method.offset_loss_scale=7"]), shapes())
    assert type(loss) is SmoothedBC and loss.smoothing == 0.1 and loss.offset_loss_scale == 7
    with pytest.raises(ValueError, match=r"method 'vbet' sets no \['smoothing'\] of its loss SmoothedBC"):
        build(load_config("train", base), shapes())
    with pytest.raises(ValueError, match="'bc' is already registered"):
        register_loss("bc")(SmoothedBC)
    with pytest.raises(TypeError, match="expected a torchrl LossModule subclass"):
        register_loss("not_a_loss")(torch.nn.Module)

    class Positional(VideoBCLoss):
        def __init__(self, encoder, action_head, smoothing: float = 0.0, **kwargs) -> None:
            super().__init__(encoder, action_head, **kwargs)

    with pytest.raises(ValueError, match=r"\['smoothing'\] are no PolicyParts fields"):
        register_loss("positional")(Positional)


def test_kitchen_anneals_its_learning_rate_and_meta_world_keeps_c_bets_constant_one():
    assert load_config("train", ["experiment=kitchen", "method=vbet"]).lr_schedule == "cosine"
    assert load_config("train", ["experiment=mw", "method=vbet"]).lr_schedule == "constant"


@pytest.mark.parametrize("method", ["wldm", "vbet", "vdt", "vima"])
def test_meta_world_standardises_its_observations_and_kitchen_keeps_them_raw(method):
    # measured on Meta-World's training combinations (configs/experiment/mw.yaml); C-BeT's raw frames on Kitchen
    assert load_config("train", ["experiment=mw", f"method={method}"]).model.standardise_obs is True
    assert load_config("train", ["experiment=kitchen", f"method={method}"]).model.standardise_obs is False
    raw = load_config("train", ["experiment=mw", f"method={method}", "model.standardise_obs=false"])
    assert raw.model.standardise_obs is False


def test_standardising_without_a_training_split_is_refused_by_name():
    from wldm.modules import make_policy

    no_split = shapes()
    del no_split.train
    with pytest.raises(ValueError, match=r"standardise_obs=True needs a dataset with a training split .* got "
                                         r"SimpleNamespace"):
        make_policy("gpt", no_split, standardise_obs=True, hidden=16, layers=1, heads=2)
    make_policy("gpt", no_split, standardise_obs=False, hidden=16, layers=1, heads=2)


def test_vima_reads_actions_in_its_trajectory_when_its_method_says_so():
    """``method.trunk.actions=true``: VIMA's trajectory interleaves the actions (its features depend on them);
    by default it reads the observations only."""
    torch.manual_seed(0)
    obs, mask = torch.randn(3, 5, 20), torch.ones(3, 5, dtype=torch.bool)
    video, video_mask = torch.randn(3, 16, 20), torch.ones(3, 16, dtype=torch.bool)
    a1, a2 = torch.randn(3, 5, 4), torch.randn(3, 5, 4)
    for extra, reads in (([], False), (["+method.trunk.actions=true"], True)):
        cfg = load_config("train", ["experiment=mw", "method=vima", *SMALL, *extra])
        parts, _ = build(cfg, shapes())
        encoder = parts.encoder.module.eval()
        assert encoder.uses_actions is reads
        if reads:
            assert not torch.allclose(encoder(obs, mask, video, video_mask, a1)[0],
                                      encoder(obs, mask, video, video_mask, a2)[0])
            with pytest.raises(ValueError, match="needs the window's actions"):
                encoder(obs, mask, video, video_mask)
        else:
            torch.testing.assert_close(encoder(obs, mask, video, video_mask)[0],
                                       encoder(obs, mask, video, video_mask, a1)[0])
