"""NoiseSchedule: NavDP's DDPM training schedule and the DDPM / DDIM samplers chosen at inference."""

import pytest
import torch

from navol.errors import ConfigError
from navol.policy.noise_schedule import NoiseSchedule, NoiseScheduleConfig


@pytest.fixture(scope="module")
def sched():
    return NoiseSchedule(NoiseScheduleConfig())


def test_add_noise_is_the_forward_process(sched):
    x0, noise = torch.randn(4, 24, 3), torch.randn(4, 24, 3)
    t = torch.tensor([0, 3, 6, 9])
    ab = sched.train.alphas_cumprod[t].view(-1, 1, 1)
    torch.testing.assert_close(sched.add_noise(x0, noise, t), ab.sqrt() * x0 + (1 - ab).sqrt() * noise)
    assert sched.num_train_timesteps == 10 and ab[-1].item() < ab[0].item()


def test_samplers_are_cached_and_ddim_starts_at_the_noisiest_step(sched):
    assert sched.sampler("ddim", 2) is sched.sampler("ddim", 2)
    assert sched.sampler("ddim", 2).timesteps.tolist() == [9, 4]  # "trailing" spacing
    assert sched.sampler("ddpm", 10).timesteps.tolist() == list(range(9, -1, -1))


def test_one_ddim_step_with_the_true_noise_recovers_x0(sched):
    g = torch.Generator().manual_seed(0)
    x0 = torch.rand(2, 24, 3, generator=g) * 1.6 - 0.8  # inside the [-1, 1] clip
    noise = torch.randn(2, 24, 3, generator=g)
    xt = sched.add_noise(x0, noise, torch.full((2,), 9))
    out = sched.step(sched.sampler("ddim", 1), noise, 9, xt, generator=None)
    torch.testing.assert_close(out, x0, atol=1e-4, rtol=0)


def test_bad_sampler_or_steps_name_the_choice(sched):
    with pytest.raises(ConfigError, match="sampler"):
        sched.sampler("euler", 2)
    with pytest.raises(ConfigError, match=r"\[1, 10\]"):
        sched.sampler("ddim", 11)
    with pytest.raises(ConfigError, match=r"\[1, 10\]"):
        sched.sampler("ddpm", 0)


@pytest.mark.parametrize("kw, field", [({"num_train_timesteps": 0}, "num_train_timesteps"),
                                       ({"beta_schedule": "cosine"}, "beta_schedule")])
def test_bad_config_names_the_field(kw, field):
    with pytest.raises(ConfigError, match=f"NoiseScheduleConfig.{field}"):
        NoiseScheduleConfig(**kw)
