"""How far one Adam step moves a hypernetwork's generated weights, against a plain MLP's at the same rate.

    python benchmarks/hypernet_step.py --out benchmarks/measurements/hypernet-step.md

With Bias-HyperInit (metazoo_rnnhn.networks.HyperNetwork) a generated layer starts as the plain layer, but
its weights W(f) = A f + a have two kinds of parameters: the head's bias a, whose gradient is the plain
layer's, and the head's weight A, whose gradient is that gradient times the embedding f. Adam steps every
parameter by about the learning rate whatever its gradient's scale, so the steps of A add up over f's
coordinates. This script builds the base network of the Pendulum cpu preset's PPO value function (the
agent's ``net_arch``, tanh) both ways, identical at initialisation, takes one Adam step on the same
regression loss, and reports, per layer, the mean absolute change of the generated weights over the batch
divided by the plain MLP's. A zero embedding gives exactly 1; larger embeddings give more.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from metazoo_rnnhn.networks import HyperNetwork, orthogonal_init
from torch import nn

from metazoo.experiment import resolve


def twin_networks(in_dim: int, embed_dim: int, hidden: list[int], seed: int) -> tuple[HyperNetwork, nn.Sequential]:
    """A hypernetwork and the plain tanh MLP that equals its generated network at initialisation."""
    torch.manual_seed(seed)
    hyper = HyperNetwork(in_dim, embed_dim, hidden, 1, activation=nn.Tanh, base_init=orthogonal_init(1.0))
    layers: list[nn.Module] = []
    for k, (head, (o, i)) in enumerate(zip(hyper.heads, hyper.shapes, strict=True)):
        layer = nn.Linear(i, o)
        with torch.no_grad():
            layer.weight.copy_(head.bias[: o * i].reshape(o, i))
            layer.bias.copy_(head.bias[o * i:])
        layers += [layer] if k == len(hyper.shapes) - 1 else [layer, nn.Tanh()]
    return hyper, nn.Sequential(*layers)


def step_ratios(embedding: torch.Tensor, hidden: list[int], lr: float = 1e-3, in_dim: int = 3,
                seed: int = 0) -> list[float]:
    """Per layer: mean |change of W(f)| over the batch after one Adam step, over the plain MLP's."""
    hyper, plain = twin_networks(in_dim, embedding.shape[1], hidden, seed)
    generator = torch.Generator().manual_seed(seed + 1)
    x = torch.randn(len(embedding), in_dim, generator=generator)
    target = torch.randn(len(embedding), 1, generator=generator)
    before = [w.detach().clone() for w, _ in hyper.base_parameters(embedding)]
    plain_layers = [m for m in plain if isinstance(m, nn.Linear)]
    plain_before = [m.weight.detach().clone() for m in plain_layers]
    for net, forward in ((hyper, lambda: hyper(x, embedding)), (plain, lambda: plain(x))):
        optimizer = torch.optim.Adam(net.parameters(), lr=lr)
        ((forward() - target) ** 2).mean().backward()
        optimizer.step()
    after = [w.detach() for w, _ in hyper.base_parameters(embedding)]
    return [((a - b).abs().mean() / (m.weight.detach() - pb).abs().mean()).item()
            for a, b, m, pb in zip(after, before, plain_layers, plain_before, strict=True)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--embed-dim", type=int, default=25, help="task embedding size (VI-HN's and RNN-HN's: 25)")
    p.add_argument("--batch", type=int, default=64, help="samples in the batch (the preset's PPO minibatch)")
    p.add_argument("--scales", type=float, nargs="+", default=[0.0, 0.3, 1.0, 3.0],
                   help="embeddings tanh(scale x N(0, 1)); 0 is the zero embedding")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    exp = resolve(method="vi-hn", agent="ppo", family="pendulum", preset="cpu")
    hidden = list(exp.agent.net_arch)
    rows = ["| embedding | mean L1 norm | generated / plain weight change, per layer |", "|---|---|---|"]
    for scale in args.scales:
        e = torch.tanh(scale * torch.randn(args.batch, args.embed_dim, generator=torch.Generator().manual_seed(2)))
        ratios = step_ratios(e, hidden, lr=exp.agent.learning_rate)
        rows.append(f"| tanh({scale:g} x N(0, 1)) | {e.abs().sum(1).mean():.1f} | "
                    f"{' / '.join(f'{r:.2f}' for r in ratios)} |")
    text = (f"One Adam step (learning rate {exp.agent.learning_rate:g}) on a {hidden} tanh base network, "
            f"{args.embed_dim}-d embeddings, batch {args.batch} (`python benchmarks/hypernet_step.py`).\n\n"
            + "\n".join(rows) + "\n")
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
