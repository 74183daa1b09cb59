"""The pose extractor g and pose applier h of crates/npr-nets, in PyTorch, timed like the
candle bench (crates/npr-nets/benches/nets.rs), and the comparison table.

The architecture is written from the Rust code (crates/npr-nets/src), layer for layer, with
the same parameter names and shapes (`extractor.block0.phi.weight`, ...), so a candle
checkpoint loads into it unchanged. Inputs are the bench's: tori from
`npr_geom::primitives::torus(n, n, 1.0, 0.35, 0.1, 1)` (n = 32 and 84: 2048 and 14112 faces),
normalized to the unit cube, face tokens (centroid + the 3x3 Jacobian of the torus against
itself), Jacobian output, loss = sum of squares.

What is timed, as in the candle bench:
- g: the forward pass (token rows gathered, embed ... global code) on a precomputed plan (the
  FPS subsets and kNN indices, built once outside the timed region, as `PoseExtractor::plan`);
  forward+backward adds `loss = sum(features^2) + sum(global^2)` and `loss.backward()`.
- h: the forward pass on a detached latent; it includes what `PoseApplier::forward` does on the
  host: the k-d tree over the keypoints and the kNN query of every face centroid (scipy cKDTree,
  `workers=-1`, like npr-geom's k-d tree queried in parallel), then the network; forward+
  backward adds `sum(J^2).backward()`.
- Protocol: criterion's, re-implemented: 1 s warm-up with doubling iteration counts, then 10
  samples over a 5 s target (linear or flat sampling chosen as criterion's `Auto` does); the
  figure is the median over samples of the per-iteration time.

Usage (normally through scripts/bench/nets.sh):
  nets_torch.py check  --peer-dir DIR            # same parameters and outputs as candle
  nets_torch.py time   --config small --faces 2k --out FILE.json
  nets_torch.py profile --config small --faces 2k --which h_forward   # torch.profiler table
  perf script -i perf.data | nets_torch.py perf-summary               # candle's, from perf
  nets_torch.py report --results DIR --criterion target/criterion [--baseline t2]
"""

import argparse
import json
import math
import os
import struct
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree
from torch import nn

# --- configurations (crates/npr-nets/src/config.rs) ------------------------------------------

DEFAULT = dict(
    extractor=dict(
        max_input_tokens=None, token_width=120, latent_dim=256, k_input=10,
        k_down=16, k_block=16, mid_points=500, keypoints=100, full_attention_blocks=3, heads=4,
        norm="Layer", pooling="Attentive",
    ),
    applier=dict(latent_dim=256, width=200, k=7, head_width=128, head_blocks=5),
)
SMALL = dict(
    extractor=dict(DEFAULT["extractor"], max_input_tokens=1500, token_width=32, latent_dim=64,
                   mid_points=192, keypoints=48, full_attention_blocks=1),
    applier=dict(DEFAULT["applier"], latent_dim=64, width=64, head_width=64, head_blocks=3),
)
CONFIGS = {"small": SMALL, "default": DEFAULT}
FACES = {"2k": 32, "14k": 84}
EPS = 1e-5

# --- inputs (npr_geom::primitives::torus, UnitCubeTransform, Tokens::faces) ------------------

MASK = (1 << 64) - 1


def torus(n, major_radius=1.0, minor_radius=0.35, jitter=0.1, seed=1):
    """`torus(n, n, ...)` of npr-geom, bit for bit (SplitMix64 jitter)."""
    state = seed

    def signed():
        nonlocal state
        state = (state + 0x9E3779B97F4A7C15) & MASK
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        z ^= z >> 31
        return (z >> 11) / float(1 << 52) - 1.0

    amp = jitter * minor_radius * 2 * math.pi / n
    pos = []
    for i in range(n):
        u = 2 * math.pi * i / n
        for j in range(n):
            v = 2 * math.pi * j / n
            ring = major_radius + minor_radius * math.cos(v)
            p = (ring * math.cos(u), ring * math.sin(u), minor_radius * math.sin(v))
            off = (signed(), signed(), signed())
            pos.append([p[0] + off[0] * amp, p[1] + off[1] * amp, p[2] + off[2] * amp])
    idx = lambda i, j: (i % n) * n + (j % n)  # noqa: E731
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            faces += [[a, b, c], [a, c, d]]
    return np.array(pos), np.array(faces, dtype=np.int64)


def case(n):
    """(face centroids  #F by 3 f64, face features  #F by 9 f32) of the unit-cube torus."""
    v, f = torus(n)
    lo, hi = v.min(0), v.max(0)
    v = (v - 0.5 * (lo + hi)) / (hi - lo).max()
    tri = v[f]
    centroids = tri.mean(1)
    # The Jacobian of a mesh against itself is the projector onto each face's plane.
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    jac = np.eye(3)[None] - normal[:, :, None] * normal[:, None, :]
    return centroids, jac.reshape(-1, 9).astype(np.float32)


# --- sampling and neighbourhoods (npr_geom::sampling, outside autograd) ----------------------


def fps(points, m, start):
    """Classic farthest point sampling from `start` (npr-geom returns the same samples)."""
    chosen = np.empty(m, dtype=np.int64)
    chosen[0] = start
    dist = np.full(len(points), np.inf)
    last = start
    for i in range(1, m):
        dist = np.minimum(dist, ((points - points[last]) ** 2).sum(1))
        last = int(dist.argmax())
        chosen[i] = last
    return chosen


class Neighbourhood:
    """`idx  #Q by k` (nearest first) and a fixed length scale (`layers::Neighbourhood`).

    The scale is a number of the model's config, never a statistic of the input; the bench's
    configurations (`NetsConfig::small()` and `default()` without `with_length_scales_of`) use
    1 at every level (`ExtractorScales::RAW`, `ApplierConfig::length_scale`).
    """

    def __init__(self, tree, queries, k, scale=1.0):
        k = min(k, tree.n)
        _, i = tree.query(queries, k=k, workers=-1)
        i = i.reshape(len(queries), k)
        self.scale = scale
        self.k = k
        self.queries = len(queries)
        self.idx = torch.from_numpy(i.reshape(-1).astype(np.int64))

    def with_extra_column(self, extra):
        out = Neighbourhood.__new__(Neighbourhood)
        rows = self.idx.view(self.queries, self.k)
        out.idx = torch.cat([rows, torch.full((self.queries, 1), extra)], 1).reshape(-1)
        out.k, out.queries, out.scale = self.k + 1, self.queries, self.scale
        return out

    def gather(self, x):
        """`x  #P by C` -> `#Q by k by C`."""
        return x.index_select(0, self.idx).view(self.queries, self.k, x.shape[1])

    def offsets(self, points, queries):
        """`(p_j - q_i) / scale`, `#Q by k by 3`."""
        return (self.gather(points) - queries.unsqueeze(1)) * (1.0 / self.scale)


def t32(points):
    return torch.from_numpy(np.ascontiguousarray(points, dtype=np.float32))


class Plan:
    """`ExtractorPlan`: level-0 rows, the three levels' positions and their neighbourhoods."""

    def __init__(self, cfg, positions, start=0):
        m = cfg["max_input_tokens"]
        if m is not None and len(positions) > m:
            self.input = fps(positions, m, start)
            start0 = 0
        else:
            self.input = np.arange(len(positions))
            start0 = start
        p0 = positions[self.input]
        p1 = p0[fps(p0, min(cfg["mid_points"], len(p0)), start0)]
        p2 = p1[fps(p1, cfg["keypoints"], 0)]
        i0, i1, i2 = cKDTree(p0), cKDTree(p1), cKDTree(p2)
        self.input_t = torch.from_numpy(self.input.astype(np.int64))
        self.positions = [t32(p0), t32(p1), t32(p2)]
        self.within = [
            Neighbourhood(i0, p0, cfg["k_input"]),
            Neighbourhood(i1, p1, cfg["k_block"]),
            Neighbourhood(i2, p2, cfg["k_block"]),
        ]
        self.down = [Neighbourhood(i0, p1, cfg["k_down"]), Neighbourhood(i1, p2, cfg["k_down"])]


# --- layers (crates/npr-nets/src/layers) -----------------------------------------------------


def dense(i, o):
    """`Dense`: nn.Linear with PyTorch's default init (candle draws the same distribution)."""
    return nn.Linear(i, o)


class Mlp(nn.Module):
    def __init__(self, i, hidden, o):
        super().__init__()
        self.fc1, self.fc2 = dense(i, hidden), dense(hidden, o)

    def forward(self, x):
        return self.fc2(F.relu(self.fc1(x)))


class Norm(nn.Module):
    """LayerNorm over channels with `gamma`, `beta` (`NormKind::Layer`)."""

    def __init__(self, dim):
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(dim))
        self.beta = nn.Parameter(torch.zeros(dim))

    def forward(self, x):
        return F.layer_norm(x, x.shape[-1:], self.gamma, self.beta, EPS)


class ResidualMlp(nn.Module):
    def __init__(self, dim, hidden):
        super().__init__()
        self.mlp, self.norm = Mlp(dim, hidden, dim), Norm(dim)

    def forward(self, x):
        return self.norm(x + self.mlp(x))


class VectorAttention(nn.Module):
    """Point Transformer block over k neighbours (`layers::VectorAttention`)."""

    def __init__(self, d):
        super().__init__()
        self.phi, self.psi, self.alpha = dense(d, d), dense(d, d), dense(d, d)
        self.delta, self.gamma = Mlp(3, d, d), Mlp(d, d, d)
        self.out, self.norm = dense(d, d), Norm(d)

    def forward(self, x, p, nbrs):
        q = self.phi(x).unsqueeze(1)
        k = nbrs.gather(self.psi(x))
        v = nbrs.gather(self.alpha(x))
        delta = self.delta(-nbrs.offsets(p, p))
        w = torch.softmax(self.gamma(q - k + delta), dim=1)
        agg = (w * (v + delta)).sum(1)
        return self.norm(x + self.out(agg))


class TransitionDown(nn.Module):
    """FPS subset + kNN grouping + attentive pooling (`layers::TransitionDown`)."""

    def __init__(self, i, o):
        super().__init__()
        self.proj, self.norm, self.score = dense(i + 3, o), Norm(o), dense(o, o)

    def forward(self, x, p, sampled, nbrs):
        grouped = torch.cat([nbrs.offsets(p, sampled), nbrs.gather(x)], 2)
        f = F.relu(self.norm(self.proj(grouped)))
        w = torch.softmax(self.score(f), dim=1)
        return (w * f).sum(1)


class FullAttention(nn.Module):
    """Multi-head self-attention over the keypoints + residual MLP (`layers::FullAttention`)."""

    def __init__(self, d, heads):
        super().__init__()
        self.pe, self.qkv, self.out = Mlp(3, d, d), dense(d, 3 * d), dense(d, d)
        self.norm, self.mlp = Norm(d), ResidualMlp(d, 2 * d)
        self.heads = heads

    def forward(self, x, p):
        m, d = x.shape
        dh = d // self.heads
        qkv = self.qkv(x + self.pe(p)).reshape(m, 3, self.heads, dh).permute(1, 2, 0, 3)
        q, k, v = qkv[0], qkv[1], qkv[2]
        scores = q @ k.transpose(1, 2) / math.sqrt(dh)
        attn = (torch.softmax(scores, dim=2) @ v).transpose(0, 1).reshape(m, d)
        return self.mlp(self.norm(x + self.out(attn)))


class CrossAttention(nn.Module):
    """Queries -> k nearest keypoints + the global token (`layers::CrossAttention`)."""

    def __init__(self, latent, width):
        super().__init__()
        self.phi, self.psi, self.alpha = dense(latent, width), dense(latent, width), dense(latent, width)
        self.delta, self.gamma = Mlp(3, width, width), Mlp(width, width, width)

    def forward(self, features, keypoints, glob, queries, nearest):
        g = glob.unsqueeze(0)
        tokens = torch.cat([features, g], 0)
        with_global = nearest.with_extra_column(features.shape[0])
        keys = with_global.gather(self.psi(tokens))
        values = with_global.gather(self.alpha(tokens))
        width = keys.shape[2]
        delta = torch.cat(
            [self.delta(-nearest.offsets(keypoints, queries)),
             torch.zeros(nearest.queries, 1, width)], 1)
        query = self.phi(g).unsqueeze(0)
        w = torch.softmax(self.gamma(delta - keys + query), dim=1)
        return (w * (values + delta)).sum(1)


# --- the networks ----------------------------------------------------------------------------


class PoseExtractor(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        w0, d = cfg["token_width"], cfg["latent_dim"]
        self.embed = dense(9, w0)
        self.block0 = VectorAttention(w0)
        self.down1 = TransitionDown(w0, w0)
        self.mlp1 = ResidualMlp(w0, 2 * w0)
        self.block1 = VectorAttention(w0)
        self.lift = dense(w0, d)
        self.down2 = TransitionDown(d, d)
        self.mlp2 = ResidualMlp(d, 2 * d)
        self.block2 = VectorAttention(d)
        for i in range(cfg["full_attention_blocks"]):
            self.add_module(f"full{i}", FullAttention(d, cfg["heads"]))
        self.nfull = cfg["full_attention_blocks"]
        self.add_module("global", Mlp(d, d, d))

    def forward(self, features, plan):
        x = features.index_select(0, plan.input_t)
        p0, p1, p2 = plan.positions
        n0, n1, n2 = plan.within
        x = self.embed(x)
        x = self.block0(x, p0, n0)
        x = self.down1(x, p0, p1, plan.down[0])
        x = self.block1(self.mlp1(x), p1, n1)
        x = self.down2(self.lift(x), p1, p2, plan.down[1])
        x = self.block2(self.mlp2(x), p2, n2)
        for i in range(self.nfull):
            x = getattr(self, f"full{i}")(x, p2)
        glob = getattr(self, "global")(x.max(0, keepdim=True).values).squeeze(0)
        return p2, x, glob


class HeadBlock(nn.Module):
    def __init__(self, a, h):
        super().__init__()
        self.fc1, self.fc2, self.proj = dense(h, h), dense(h, h), dense(a, h)


class PoseApplier(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        a, h = cfg["width"], cfg["head_width"]
        self.k = cfg["k"]
        self.attn = CrossAttention(cfg["latent_dim"], a)
        self.input = dense(a, h)
        for i in range(cfg["head_blocks"]):
            self.add_module(f"block{i}", HeadBlock(a, h))
        self.nblocks = cfg["head_blocks"]
        self.out = dense(h, 9)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, keypoints, features, glob, queries):
        # As PoseApplier::forward: keypoints to the host, k-d tree, kNN of every query.
        kp = keypoints.detach().double().numpy()
        nearest = Neighbourhood(cKDTree(kp), queries, self.k)
        q = t32(queries)
        a = self.attn(features, keypoints, glob, q, nearest)
        h = self.input(a)
        for i in range(self.nblocks):
            b = getattr(self, f"block{i}")
            h = h + b.fc2(F.relu(b.fc1(F.relu(h)) + b.proj(a)))
        out = self.out(F.relu(h))
        return (out + torch.eye(3).reshape(1, 9)).reshape(len(queries), 3, 3)


class PoseNets(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.extractor = PoseExtractor(cfg["extractor"])
        self.applier = PoseApplier(cfg["applier"])


def parameter_count(module):
    return sum(p.numel() for p in module.parameters())


# --- the candle peer files (benches/nets.rs, NPR_NETS_PEER_DIR) ------------------------------


def read_safetensors(path):
    raw = Path(path).read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    out = {}
    for name, meta in header.items():
        if name == "__metadata__":
            continue
        assert meta["dtype"] == "F32", (name, meta["dtype"])
        lo, hi = meta["data_offsets"]
        out[name] = torch.from_numpy(
            np.frombuffer(raw[8 + n + lo:8 + n + hi], dtype="<f4").reshape(meta["shape"]).copy())
    return out


def check(peer_dir):
    """Loads candle's weights, compares names, shapes, outputs and gradients on the 2k torus."""
    torch.manual_seed(0)
    centroids, feats = case(FACES["2k"])
    ok = True
    for name, cfg in CONFIGS.items():
        meta = json.loads((Path(peer_dir) / f"{name}.json").read_text())["config"]
        if meta["variant"] != "jacobian":
            print(f"config {name}.variant: candle {meta['variant']!r}, here 'jacobian'")
            ok = False
        for part in ("extractor", "applier"):
            for key, value in cfg[part].items():
                if meta[part][key] != value:
                    print(f"config {name}.{part}.{key}: candle {meta[part][key]!r}, here {value!r}")
                    ok = False
        nets = PoseNets(cfg)
        weights = read_safetensors(Path(peer_dir) / f"{name}.safetensors")
        mine = dict(nets.named_parameters())
        shapes_c = {k: list(v.shape) for k, v in weights.items()}
        shapes_t = {k: list(v.shape) for k, v in mine.items()}
        count_c = sum(v.numel() for v in weights.values())
        print(f"{name}: candle {len(shapes_c)} tensors / {count_c} parameters; "
              f"torch {len(shapes_t)} tensors / {parameter_count(nets)} parameters")
        if shapes_c != shapes_t:
            ok = False
            print("  names/shapes differ (candle, torch):",
                  {k: (shapes_c.get(k), shapes_t.get(k)) for k in set(shapes_c) | set(shapes_t)
                   if shapes_c.get(k) != shapes_t.get(k)})
            continue
        with torch.no_grad():
            for k, v in weights.items():
                mine[k].copy_(v)
        ref = read_safetensors(Path(peer_dir) / f"{name}-2k.safetensors")
        g, h = nets.extractor, nets.applier
        plan = Plan(cfg["extractor"], centroids)
        kp, x, glob = g(torch.from_numpy(feats), plan)
        ((x ** 2).sum() + (glob ** 2).sum()).backward()
        jac = h(kp.detach(), x.detach(), glob.detach(), centroids)
        (jac ** 2).sum().backward()
        got = {
            "keypoints": kp, "features": x, "global": glob, "jacobians": jac,
            "grad.extractor.embed.weight": g.embed.weight.grad,
            "grad.applier.out.weight": h.out.weight.grad,
        }
        for k, want in ref.items():
            err = (got[k].detach() - want).abs().max().item()
            rel = err / max(want.abs().max().item(), 1e-30)
            flag = "ok" if rel < 1e-3 else "DIFFERS"
            ok &= rel < 1e-3
            print(f"  {k:30s} max |torch - candle| = {err:.2e} (relative {rel:.1e}) {flag}")
    print("same architecture: " + ("yes" if ok else "NO"))
    return ok


# --- timing (criterion's protocol) -----------------------------------------------------------


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
CLOCK = CLOCKS["wall"]


def criterion_like(fn, warm_up=1.0, target=5.0, samples=10):
    """Median per-iteration time (ms) over `samples`, as criterion 0.8 measures it, on CLOCK
    (wall time, or the CPU time of all the process's threads, as the bench's ProcessCpuTime)."""
    iters, total_iters, t0 = 1, 0, CLOCK()
    while True:
        for _ in range(iters):
            fn()
        total_iters += iters
        elapsed = CLOCK() - t0
        if elapsed >= warm_up:
            break
        iters *= 2
    met = elapsed / total_iters
    runs = samples * (samples + 1) // 2
    d = max(1, math.ceil(target / met / runs))
    if runs * d * met > 2 * target:  # criterion's Auto: flat sampling for slow routines
        counts = [max(1, math.ceil(target / met / samples))] * samples
    else:
        counts = [d * (i + 1) for i in range(samples)]
    per_iter = []
    for n in counts:
        t = CLOCK()
        for _ in range(n):
            fn()
        per_iter.append((CLOCK() - t) / n)
    return float(np.median(per_iter)) * 1e3, counts


def time_case(config, faces, threads):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = CONFIGS[config]
    nets = PoseNets(cfg)
    g, h = nets.extractor, nets.applier
    centroids, feats = case(FACES[faces])
    feats_t = torch.from_numpy(feats)
    t = time.perf_counter()
    plan = Plan(cfg["extractor"], centroids)
    plan_ms = (time.perf_counter() - t) * 1e3

    def g_forward():
        return g(feats_t, plan)

    def g_forward_backward():
        nets.zero_grad(set_to_none=True)
        _, x, glob = g(feats_t, plan)
        ((x ** 2).sum() + (glob ** 2).sum()).backward()

    kp, x, glob = (t.detach() for t in g(feats_t, plan))

    def h_forward():
        return h(kp, x, glob, centroids)

    def h_forward_backward():
        nets.zero_grad(set_to_none=True)
        (h(kp, x, glob, centroids) ** 2).sum().backward()

    def knn_only():
        return Neighbourhood(cKDTree(kp.double().numpy()), centroids, h.k)

    res = {"config": config, "faces": faces, "threads": torch.get_num_threads(),
           "clock": "cpu" if CLOCK is CLOCKS["cpu"] else "wall",
           "plan_ms": plan_ms, "parameters": parameter_count(nets), "times": {}}
    for name, fn in [("g_forward", g_forward), ("g_forward_backward", g_forward_backward),
                     ("h_forward", h_forward), ("h_forward_backward", h_forward_backward)]:
        ms, counts = criterion_like(fn)
        res["times"][name] = ms
        print(f"torch {config} {name}_{faces}: {ms:.2f} ms (iterations per sample {counts})",
              flush=True)
    for name, fn in [("g_forward", g_forward), ("h_forward", h_forward)]:
        with torch.inference_mode():
            ms, _ = criterion_like(fn)
        res["times"][name + "_inference_mode"] = ms
        print(f"torch {config} {name}_{faces} under inference_mode: {ms:.2f} ms", flush=True)
    ms, _ = criterion_like(knn_only, warm_up=0.3, target=1.0)
    res["times"]["h_knn"] = ms
    print(f"torch {config} h kNN alone ({faces}, cKDTree): {ms:.2f} ms", flush=True)
    return res


def profile_case(config, faces, threads, which, rows):
    """torch.profiler table of one routine (for the explanation in docs/benchmarks.md)."""
    from torch.profiler import ProfilerActivity, profile
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = CONFIGS[config]
    nets = PoseNets(cfg)
    g, h = nets.extractor, nets.applier
    centroids, feats = case(FACES[faces])
    feats_t = torch.from_numpy(feats)
    plan = Plan(cfg["extractor"], centroids)
    kp, x, glob = (t.detach() for t in g(feats_t, plan))

    def run():
        nets.zero_grad(set_to_none=True)
        if which.startswith("g"):
            _, xx, gg = g(feats_t, plan)
            loss = (xx ** 2).sum() + (gg ** 2).sum()
        else:
            loss = (h(kp, x, glob, centroids) ** 2).sum()
        if which.endswith("backward"):
            loss.backward()

    for _ in range(2):
        run()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            run()
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows))


# --- candle's profile (perf) -----------------------------------------------------------------

PERF_OPS = [
    (r"GradStore::or_insert", "gradient init (zeros_like)"),
    (r"drop_(in_place|slow)<(candle_core::tensor::Tensor_|alloc::sync::Arc<lock_api::rwlock)",
     "free (drop of a tensor)"),
    (r"NeighbourSoftmaxGrad", "neighbour_softmax (backward)"),
    (r"NeighbourSoftmax\b", "neighbour_softmax"),
    (r"candle_core::tensor::Tensor::(\w+)", None),
    (r"candle_core::tensor_cat::<impl candle_core::tensor::Tensor>::(\w+)", None),
    (r"candle_core::backprop::<impl candle_core::tensor::Tensor>::backward", "backward bookkeeping"),
]


def perf_summary(stream, rows):
    """Sums `perf script` samples of the timed routine by phase and candle op (leaf-most
    `Tensor::<op>` frame), with the share spent in the kernel (page faults on fresh buffers)."""
    import re
    from collections import Counter
    pats = [(re.compile(p), label) for p, label in PERF_OPS]
    total, counts, kernel = 0, Counter(), Counter()

    def flush(frames):
        nonlocal total
        if not frames or not any("criterion::routine" in f for _, f in frames):
            return
        total += 1
        phase = "backward" if any("backprop::<impl candle_core::tensor::Tensor>::backward" in f
                                  for _, f in frames) else "forward"
        op = "other"
        for _, f in frames:
            hit = next(((m, label) for rx, label in pats if (m := rx.search(f))), None)
            if hit:
                m, label = hit
                op = label or m.group(1)
                break
        counts[(phase, op)] += 1
        if frames[0][0].startswith("ffffffff"):
            kernel[(phase, op)] += 1

    frames = []
    for line in stream:
        line = line.rstrip("\n")
        if not line.strip():
            flush(frames)
            frames = []
        elif line.startswith(("\t", " ")):
            parts = line.strip().split(" ", 1)
            frames.append((parts[0], parts[1] if len(parts) > 1 else ""))
    flush(frames)
    k = sum(kernel.values())
    print(f"{total} samples in the timed routine; {100 * k / max(total, 1):.1f}% in the kernel")
    print("| phase | candle op | share | of which kernel |")
    print("| --- | --- | ---: | ---: |")
    for (phase, op), n in counts.most_common(rows):
        print(f"| {phase} | {op} | {100 * n / total:.1f}% | {100 * kernel[(phase, op)] / total:.1f}% |")


# --- the comparison table --------------------------------------------------------------------


def criterion_ms(root, group, name, baseline):
    est = Path(root) / group / name / baseline / "estimates.json"
    if not est.exists():
        return None
    return json.loads(est.read_text())["median"]["point_estimate"] / 1e6


def report(results, criterion, baseline):
    rows, clock = [], "wall"
    for config in CONFIGS:
        for faces in FACES:
            path = Path(results) / f"{config}_{faces}.json"
            if not path.exists():
                continue
            r = json.loads(path.read_text())
            clock = r.get("clock", "wall")
            for name in ["g_forward", "g_forward_backward", "h_forward", "h_forward_backward"]:
                c = criterion_ms(criterion, f"nets_{config}", f"{name}_{faces}", baseline)
                tt = r["times"][name]
                inf = r["times"].get(name + "_inference_mode")
                rows.append((config, faces, name, c, tt, inf))
    unit = "ms" if clock == "wall" else "ms CPU"
    print(f"| config | faces | routine | candle ({unit}) | PyTorch ({unit}) | PyTorch / candle "
          f"| PyTorch inference_mode ({unit}) |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: |")
    for config, faces, name, c, tt, inf in rows:
        ratio = f"{tt / c:.2f}" if c else "–"
        cs = f"{c:.1f}" if c else "–"
        infs = f"{inf:.1f}" if inf is not None else ""
        print(f"| {config} | {faces} | {name.replace('_', ' ').replace('forward backward', 'forward+backward')} "
              f"| {cs} | {tt:.1f} | {ratio} | {infs} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check")
    c.add_argument("--peer-dir", required=True)
    t = sub.add_parser("time")
    t.add_argument("--config", choices=CONFIGS, required=True)
    t.add_argument("--faces", choices=FACES, required=True)
    t.add_argument("--threads", type=int, default=os.cpu_count())
    t.add_argument("--out", required=True)
    t.add_argument("--clock", choices=CLOCKS, default="wall",
                   help="wall time, or CPU time of the whole process (NPR_NETS_CPU_TIME)")
    p = sub.add_parser("profile")
    p.add_argument("--config", choices=CONFIGS, required=True)
    p.add_argument("--faces", choices=FACES, required=True)
    p.add_argument("--which", choices=["g_forward", "g_forward_backward", "h_forward",
                                       "h_forward_backward"], required=True)
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--rows", type=int, default=25)
    ps = sub.add_parser("perf-summary", help="reads `perf script` output of the candle bench")
    ps.add_argument("--rows", type=int, default=25)
    r = sub.add_parser("report")
    r.add_argument("--results", required=True)
    r.add_argument("--criterion", required=True)
    r.add_argument("--baseline", default="new", help="criterion baseline folder (--save-baseline)")
    a = ap.parse_args()
    if a.cmd == "check":
        sys.exit(0 if check(a.peer_dir) else 1)
    if a.cmd == "time":
        global CLOCK
        CLOCK = CLOCKS[a.clock]
        res = time_case(a.config, a.faces, a.threads)
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(res, indent=1))
    elif a.cmd == "perf-summary":
        perf_summary(sys.stdin, a.rows)
    elif a.cmd == "profile":
        profile_case(a.config, a.faces, a.threads, a.which, a.rows)
    else:
        report(a.results, a.criterion, a.baseline)


if __name__ == "__main__":
    main()
