"""A one-layer GRU unrolled with a hand-written backward pass, for the methods whose networks own a GRU.

``nn.GRU`` on a CPU runs its forward pass as one fused kernel, but autograd records every small op of
every step for the backward pass, so a long unroll with a small batch spends most of its backward in
per-op overhead. ``unroll`` keeps the forward pass's gates and writes the backward pass as a dozen ops
per step on (B, 3H) tensors, with the weight gradients as two matmuls over all steps at once. The
equations are ``nn.GRU``'s, so outputs and gradients equal autograd's through ``nn.GRU`` up to float
rounding (``tests/test_gru.py``); whether it is the faster of the two depends on the unroll's shape
(``HAND_BACKWARD_STEPS``).
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

#: Unrolls of at least this many steps backpropagate through ``GRUUnroll`` in ``RecurrentFeatures``;
#: shorter ones through ``nn.GRU``'s autograd. Forward and backward, one process alternating the two
#: (``benchmarks/measurements/gru-unroll.md``): 4 chunks x 64 steps 1.8x faster by hand, 4 x 72 (128 units)
#: 1.5x; 32 x 8 steps within the noise of each other. The cpu preset's 8-step chunks thus keep ``nn.GRU``,
#: the code path their ledger runs were made with.
HAND_BACKWARD_STEPS = 16


class GRUUnroll(torch.autograd.Function):
    """``nn.GRU``'s one-layer recurrence over (B, T, I) inputs from a state (B, H), with a hand-written backward.

    r, z = sigmoid, n = tanh(W_in x + b_in + r (W_hn h + b_hn)), h' = (1 - z) n + z h. Returns the T
    hidden states (B, T, H) after each step; gradients flow to the inputs, the four parameters and the
    initial state.
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, h0: torch.Tensor, w_ih: torch.Tensor, w_hh: torch.Tensor,
                b_ih: torch.Tensor, b_hh: torch.Tensor) -> torch.Tensor:
        size = w_hh.shape[1]
        two = 2 * size
        # b_hr and b_hz add to the input projection; only b_hn sits inside r * (W_hn h + b_hn)
        inner = torch.cat([torch.zeros_like(b_hh[:two]), b_hh[two:]])
        gi = F.linear(x.transpose(0, 1), w_ih, b_ih + b_hh - inner)  # (T, B, 3H): all steps in one matmul
        gi_rz, gi_n, w_hh_t = gi[..., :two], gi[..., two:], w_hh.T
        h = h0
        hs, rzs, ns, ghs = [h], [], [], []
        for t in range(len(gi)):
            gh = torch.addmm(inner, h, w_hh_t)
            rz = torch.sigmoid(gi_rz[t] + gh[:, :two])
            n = torch.tanh(torch.addcmul(gi_n[t], rz[:, :size], gh[:, two:]))
            h = torch.lerp(n, h, rz[:, size:])  # (1 - z) n + z h
            hs.append(h)
            rzs.append(rz)
            ns.append(n)
            ghs.append(gh)
        hidden = torch.stack(hs)  # (T + 1, B, H)
        hn = torch.stack(ghs)[..., two:]
        ctx.save_for_backward(x, w_ih, w_hh, hidden, torch.stack(rzs), torch.stack(ns), hn)
        return hidden[1:].transpose(0, 1)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w_ih, w_hh, hidden, rz, n, hn = ctx.saved_tensors
        size = w_hh.shape[1]
        grad = grad.transpose(0, 1)
        r, z = rz[..., :size], rz[..., size:]
        to_z = (hidden[:-1] - n) * z * (1 - z)  # dh -> pre-activation of z
        to_n = (1 - z) * (1 - n * n)  # dh -> pre-activation of n
        to_r = hn * r * (1 - r)  # pre-activation of n -> pre-activation of r
        dh = torch.zeros_like(grad[0])
        d_ghs, dns = [], []
        for t in range(len(grad) - 1, -1, -1):
            dh = dh + grad[t]
            dn = dh * to_n[t]
            d_gh = torch.cat([dn * to_r[t], dh * to_z[t], dn * r[t]], dim=1)
            dh = torch.addmm(dh * z[t], d_gh, w_hh)
            d_ghs.append(d_gh)
            dns.append(dn)
        d_gh = torch.stack(d_ghs[::-1])  # (T, B, 3H)
        d_gi = torch.cat([d_gh[..., : 2 * size], torch.stack(dns[::-1])], dim=-1)
        flat_gi, flat_gh = d_gi.reshape(-1, d_gi.shape[-1]), d_gh.reshape(-1, d_gh.shape[-1])
        grad_x = (d_gi @ w_ih).transpose(0, 1) if ctx.needs_input_grad[0] else None
        grad_w_ih = flat_gi.T @ x.transpose(0, 1).reshape(-1, x.shape[-1])
        grad_w_hh = flat_gh.T @ hidden[:-1].reshape(-1, size)
        grad_h0 = dh if ctx.needs_input_grad[1] else None
        return grad_x, grad_h0, grad_w_ih, grad_w_hh, flat_gi.sum(0), flat_gh.sum(0)


def unroll(gru: nn.GRU, x: torch.Tensor, h0: torch.Tensor | None = None) -> torch.Tensor:
    """The hidden states (B, T, H) of one-layer, batch-first ``gru`` over inputs ``x`` (B, T, I) from ``h0``
    (B, H; zeros if None), through ``GRUUnroll``."""
    if gru.num_layers != 1 or not gru.batch_first or gru.bidirectional or not gru.bias:
        raise ValueError("unroll takes a one-layer, batch-first, unidirectional nn.GRU with biases")
    if h0 is None:
        h0 = x.new_zeros(x.shape[0], gru.hidden_size)
    return GRUUnroll.apply(x, h0, gru.weight_ih_l0, gru.weight_hh_l0, gru.bias_ih_l0, gru.bias_hh_l0)
