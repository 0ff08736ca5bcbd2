import math

import pytest
import torch

from ado_gym.orchestration.residual import (
    discount_weights,
    discounted_residual_error,
    pose_errors,
    rotation_matrices,
)


def test_weights_follow_the_paper():
    w = discount_weights(5, 0.9)
    lam = 0.9
    expected = torch.tensor([(1 - lam) / (1 - lam**5) * lam**j for j in range(5)])
    torch.testing.assert_close(w, expected.float())
    torch.testing.assert_close(discount_weights(4, 1.0), torch.full((4,), 0.25))


def test_rotation_matrices_are_zyx():
    rpy = torch.tensor([0.1, -0.2, 0.3])
    r = rotation_matrices(rpy)
    c, s_ = math.cos, math.sin
    rx = torch.tensor([[1, 0, 0], [0, c(0.1), -s_(0.1)], [0, s_(0.1), c(0.1)]])
    ry = torch.tensor([[c(-0.2), 0, s_(-0.2)], [0, 1, 0], [-s_(-0.2), 0, c(-0.2)]])
    rz = torch.tensor([[c(0.3), -s_(0.3), 0], [s_(0.3), c(0.3), 0], [0, 0, 1]])
    torch.testing.assert_close(r, rz @ ry @ rx)


def test_errors_of_known_offsets():
    true = torch.zeros(3, 12)
    pred = true.clone()
    pred[1, :3] = torch.tensor([0.3, 0.4, 0.0])  # 0.5 m off
    pred[2, 5] = 0.25  # 0.25 rad yaw off
    e_pos, e_rot = pose_errors(pred, true)
    torch.testing.assert_close(e_pos, torch.tensor([0.0, 0.5, 0.0]))
    torch.testing.assert_close(e_rot, torch.tensor([0.0, 0.0, 0.25]), atol=1e-4, rtol=0)
    # a yaw error across the +-pi seam is small, not 2 pi
    pred2, true2 = torch.zeros(1, 12), torch.zeros(1, 12)
    pred2[0, 5], true2[0, 5] = math.pi - 0.05, -math.pi + 0.05
    assert pose_errors(pred2, true2)[1].item() == pytest.approx(0.1, abs=1e-3)


def test_discounted_error_of_a_constant_offset_is_that_offset():
    true = torch.zeros(4, 11, 12)
    pred = true.clone()
    pred[:, 1:, 0] = 0.2
    e = discounted_residual_error(pred, true, 0.9)
    torch.testing.assert_close(e, torch.full((4,), 0.2))
    pred[:, 0, 0] = 5.0  # the shared start state does not count
    torch.testing.assert_close(discounted_residual_error(pred, true, 0.9), torch.full((4,), 0.2))
