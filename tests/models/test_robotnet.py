"""RobotNet against the facts seed 000 §3.1 states (Figs. 2–3, eqs. 1–4) and the choices documented
in ``lidarinspect.models.networks.robotnet``."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from lidarinspect.core.errors import ParameterError
from lidarinspect.models import create_model
from lidarinspect.models.networks._robotnet_parts import (
    Attention,
    CAttention,
    DPModule,
    SAttention,
    window_conv,
)
from lidarinspect.models.networks.robotnet import RobotNet
from lidarinspect.models.ops import knn


def n_params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


@pytest.fixture(scope="module")
def net() -> RobotNet:
    torch.manual_seed(0)
    return create_model("robotnet", num_classes=8, in_channels=3).eval()


def cloud(b: int = 2, n: int = 200, seed: int = 0) -> torch.Tensor:
    return torch.rand(b, n, 3, generator=torch.Generator().manual_seed(seed)) * 3


def test_attention_parameter_counts_are_the_papers(net):
    for att in (net.attention1, net.attention2, net.attention3):
        assert n_params(att.c_attention) == 512  # 64·4 + 4·64
        assert n_params(att.s_attention) == 14  # 2·7
        assert att.c_attention.c0.out_channels == 64 // 16
        assert att.s_attention.conv.kernel_size == (7,)
    assert n_params(CAttention(64)) == 512 and n_params(SAttention()) == 14


def test_dp_modules_depthwise_kernel3_depth128_pointwise_kernel5_depth64(net):
    for dp in (net.block2.third, net.dp1, net.dp2):
        assert isinstance(dp, DPModule)
        dw, pw = dp.depthwise, dp.pointwise
        assert isinstance(dw, nn.Conv1d) and isinstance(pw, nn.Conv1d)
        assert dw.kernel_size == (3,) and dw.out_channels == 128
        assert dw.groups == dw.in_channels > 1 and dw.weight.shape[1] == 1  # depthwise (grouped)
        assert pw.kernel_size == (5,) and pw.out_channels == 64 and pw.groups == 1
    assert net.block2.third.depthwise.in_channels == 128  # Block2: 64 summed + 64 centre features
    assert net.dp2.depthwise.in_channels == 64  # depth multiplier 2


def test_block_structure_and_k16(net):
    assert net.k == 16
    for blk in (net.block1, net.block2, net.block3):
        assert isinstance(blk.edge_conv, nn.Conv2d)
        assert isinstance(blk.local.delta_conv, nn.Conv1d) and blk.local.delta_conv.in_channels == 3
    assert isinstance(net.block1.third, nn.Conv1d) and isinstance(net.block3.third, nn.Conv1d)
    assert net.block1.edge_conv.in_channels == 3 + 3  # [Δxyz; input features of the neighbour]
    xyz = cloud()
    idx = net.neighbours(xyz)
    assert idx.shape == (2, 200, 16)
    assert torch.equal(idx[..., 0], torch.arange(200).expand(2, 200))  # the point itself is included


def test_bias_only_where_the_paper_allows(net):
    attention_convs = set()
    for att in (net.attention1, net.attention2, net.attention3):
        attention_convs |= {id(att.c_attention.c0), id(att.c_attention.c1), id(att.s_attention.conv)}
    convs = [m for m in net.modules() if isinstance(m, nn.Conv1d | nn.Conv2d)]
    assert len(attention_convs) == 9
    for m in convs:
        if id(m) in attention_convs:
            assert m.bias is None
        else:
            assert m.bias is not None
    assert not any(isinstance(m, nn.BatchNorm1d | nn.BatchNorm2d) for m in net.modules())


def test_attention_keeps_shapes_and_uses_eqs_3_4():
    torch.manual_seed(0)
    att = Attention(64)
    x = torch.rand(2, 50, 64)
    idx = knn(cloud(2, 50), cloud(2, 50), 16)
    out = att(x, idx)
    assert out.shape == x.shape
    w_c = att.c_attention(x)
    assert w_c.shape == (2, 1, 64) and ((w_c > 0) & (w_c < 1)).all()
    x2 = w_c * x
    w_s = att.s_attention(x2, idx)
    assert w_s.shape == (2, 50, 1)
    assert torch.allclose(out, w_s * x2)


def test_c_attention_is_eq1():
    torch.manual_seed(0)
    ca = CAttention(64)
    x = torch.rand(3, 40, 64)
    def mlp(pooled: torch.Tensor) -> torch.Tensor:  # (B, C) → (B, C, 1), convolutions as in Fig. 3
        return F.conv1d(F.relu(F.conv1d(pooled[..., None], ca.c0.weight)), ca.c1.weight)

    ref = torch.sigmoid(mlp(x.mean(1)) + mlp(x.amax(1)))  # eq. (1), pooling over the points
    assert torch.allclose(ca(x), ref.transpose(1, 2), atol=1e-6)


@pytest.mark.parametrize("groups,c_in,c_out,kernel", [(1, 6, 4, 5), (6, 6, 6, 3), (6, 6, 12, 3), (1, 2, 1, 7)])
def test_window_conv_is_a_conv_over_the_nearest_points(groups, c_in, c_out, kernel):
    torch.manual_seed(0)
    conv = nn.Conv1d(c_in, c_out, kernel, groups=groups, bias=True)
    x = torch.rand(2, 30, c_in)
    idx = knn(cloud(2, 30), cloud(2, 30), 16)
    out = window_conv(conv, x, idx)
    b_i = torch.arange(2)[:, None, None]
    win = x[b_i, idx[..., :kernel]]  # (B, N, K, C)
    ref = conv(win.reshape(60, kernel, c_in).transpose(1, 2)).reshape(2, 30, c_out)
    assert out.shape == (2, 30, c_out)
    assert torch.allclose(out, ref, atol=1e-5)


def test_factored_edge_convolution_equals_the_literal_one(net):
    xyz = cloud(2, 100)
    idx = net.neighbours(xyz)
    delta = xyz[torch.arange(2)[:, None, None], idx] - xyz[:, :, None]
    feats = torch.rand(2, 100, 64)
    for blk, f in ((net.block1, xyz), (net.block2, feats), (net.block3, feats)):
        edge = blk.edge_features(f, xyz, idx)
        assert torch.allclose(edge, blk.edge_features_direct(f, xyz, idx), atol=1e-5)
        weights = blk.local.weights(xyz, idx)
        assert torch.allclose(weights, blk.local.weights_direct(delta), atol=1e-5)
        literal = torch.cat([(blk.local.weights_direct(delta) * blk.edge_features_direct(f, xyz, idx)).sum(2), f], -1)
        assert torch.allclose(blk.aggregate(f, xyz, idx), literal, atol=1e-4)
        assert torch.allclose(blk.local(edge, xyz, idx, f), literal, atol=1e-4)


def test_small_clouds_and_options():
    torch.manual_seed(0)
    net = create_model("robotnet").eval()
    with torch.no_grad():
        for n in (1, 5, 16):
            out = net(cloud(2, n))
            assert out.shape == (2, n, 8) and torch.isfinite(out).all()
    net8 = create_model("robotnet", k=8, in_channels=4, num_classes=3)
    assert net8.neighbours(cloud(1, 50)).shape == (1, 50, 8)
    assert net8(torch.rand(1, 50, 4)).shape == (1, 50, 3)
    with pytest.raises(ParameterError, match="k must be"):
        create_model("robotnet", k=6)


def test_size_is_the_documented_one(net):
    assert n_params(net) == 161_586
    assert n_params(create_model("robotnet", num_classes=8)) == 161_586


def test_the_graph_export_form_equals_the_eager_rank_loops(net, monkeypatch):
    """Under torch.export the per-rank loops become one gather and one sum (for TVM): same outputs."""
    from lidarinspect.models.networks import _robotnet_parts

    x = cloud(2, 120, seed=5)
    with torch.no_grad():
        eager = net(x)
        monkeypatch.setattr(_robotnet_parts, "_graph_export", lambda: True)
        vectorised = net(x)
        exported = torch.export.export(net, (x,)).module()(x)
    assert torch.allclose(vectorised, eager, atol=1e-4)
    assert torch.allclose(exported, eager, atol=1e-4)
