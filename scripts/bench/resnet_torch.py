"""The ResNet-18 of crates/npr-vision in PyTorch, timed like its candle bench
(crates/npr-vision/benches/resnet.rs): one training step (forward in train mode,
cross-entropy, backward, AdamW step) of 64 images and one inference batch of 128 images
(eval mode, no grad), ImageNet stem, width 64, 64 by 64 inputs, 16 classes.

The network is written out (torchvision is not in the venv) with torchvision's layout:
conv1, bn1, (3x3 max pool, stride 2, padding 1), layer1..4 of 2 basic blocks, 1x1 stride-2
projection shortcuts, global average pool, fc.

Protocol: 3 warm-up iterations, then the median of 10 timed iterations, on 2 threads.

Usage: .venv-torch/bin/python resnet_torch.py [--threads 2]
"""

import argparse
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class Block(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        s = x if self.downsample is None else self.downsample(x)
        return F.relu(y + s)


class ResNet18(nn.Module):
    def __init__(self, classes, w=64):
        super().__init__()
        self.conv1 = nn.Conv2d(3, w, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w)
        cin = w
        for i, cout in enumerate([w, 2 * w, 4 * w, 8 * w]):
            stride = 1 if i == 0 else 2
            setattr(self, f"layer{i + 1}", nn.Sequential(Block(cin, cout, stride), Block(cout, cout, 1)))
            cin = cout
        self.fc = nn.Linear(8 * w, classes)

    def forward(self, x):
        x = F.max_pool2d(F.relu(self.bn1(self.conv1(x))), 3, 2, 1)
        for i in range(4):
            x = getattr(self, f"layer{i + 1}")(x)
        return self.fc(x.mean((2, 3)))


def median_time(f, warmup=3, iters=10):
    for _ in range(warmup):
        f()
    times = []
    for _ in range(iters):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times), max(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    net = ResNet18(16)
    print("parameters (16 classes):", sum(p.numel() for p in net.parameters()))
    print("parameters (1000 classes):", sum(p.numel() for p in ResNet18(1000).parameters()))
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=0.05)
    x = torch.randn(64, 3, 64, 64)
    y = torch.arange(64) % 16

    def step():
        net.train()
        opt.zero_grad(set_to_none=True)
        loss = F.cross_entropy(net(x), y)
        loss.backward()
        opt.step()
        return loss.item()

    xi = torch.randn(128, 3, 64, 64)

    def infer():
        net.eval()
        with torch.no_grad():
            return net(xi).numpy()

    for name, f in [("train_step_batch64", step), ("inference_batch128", infer)]:
        med, lo, hi = median_time(f)
        print(f"torch {torch.__version__} threads={args.threads} {name}: median {med * 1e3:.1f} ms (min {lo * 1e3:.1f}, max {hi * 1e3:.1f})")


if __name__ == "__main__":
    main()
