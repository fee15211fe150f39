#!/usr/bin/python3
"""Our kernels and PyTorch's on the same shapes, interleaved in one run.

    /usr/bin/python3 scripts/bench_vs_torch.py [--json] [--rounds 5] [--bench build/bin/pnp_bench]

Each round times every case once in PyTorch (in this process, torch.set_num_threads(2)) and
once in ours (build/bin/pnp_bench, a Google Benchmark binary, one case per call); the figures
are medians over the rounds, so both sides see the same machine state. ratio = torch_ms /
ours_ms: above 1 means we are faster; for the convolution and backbone cases PyTorch runs in
both memory formats (NCHW and channels_last) and torch_ms is the faster; the convolution cases
run ours in both too (conv2d and conv2d_nhwc) and ours_ms is our faster (the backbone runs
channels-last inside, Note [Channels-last backbone], so its rows have one); the online-frame cases
have no PyTorch counterpart (ours alone). GFLOP/s counts 2*M*N*K per GEMM and, for a convolution,
three GEMM-sized products (forward, dX, dW): the direct convolution's arithmetic on both sides,
so where ours runs Winograd (3x3 stride 1, Note [Winograd convolution]) its figure is a
direct-equivalent rate and can exceed the machine's peak.

OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE are removed from the environment of this command (they
force OpenBLAS onto its AVX2 kernel on these machines); the machine state goes to stderr.
With --json, one JSON object per case on stdout; otherwise a table.

Needs Debian's python3-torch (scripts/setup.sh --with-torch) and a Release build of pnp_bench.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

for var in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
    os.environ.pop(var, None)  # before torch loads its BLAS

import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

THREADS = 2


def gemm_case(m, k, n):
    a = torch.randn(m, k)
    b = torch.randn(k, n)
    return (lambda: torch.mm(a, b)), 2.0 * m * n * k


def conv_case(cin, cout, hw, stride, channels_last=False):
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    x = torch.randn(1, cin, hw, hw).to(memory_format=fmt).requires_grad_()
    w = (0.05 * torch.randn(cout, cin, 3, 3)).to(memory_format=fmt).requires_grad_()
    b = torch.zeros(cout, requires_grad=True)
    ho = (hw + 2 - 3) // stride + 1
    gy = torch.randn(1, cout, ho, ho).to(memory_format=fmt)

    def run():
        x.grad = w.grad = b.grad = None
        y = F.conv2d(x, w, b, stride=stride, padding=1)
        y.backward(gy)

    return run, 3.0 * 2.0 * cout * cin * 9 * ho * ho


def lstm_case():
    lstm = torch.nn.LSTM(128, 128, batch_first=True)
    x = torch.randn(50, 16, 128, requires_grad=True)
    g = torch.randn(50, 16, 128)

    def run():
        lstm.zero_grad()
        x.grad = None
        out, _ = lstm(x)
        (out * g).sum().backward()

    return run, 3 * 16 * 2.0 * 50 * 512 * 256  # forward + 2 backward GEMM-equivalents per step


def mlp_case():
    mlp = torch.nn.Sequential(torch.nn.Linear(256, 128), torch.nn.ReLU(), torch.nn.Linear(128, 128), torch.nn.ReLU(),
                              torch.nn.Linear(128, 1))
    x = torch.randn(2500, 256, requires_grad=True)

    def run():
        mlp.zero_grad()
        x.grad = None
        mlp(x).sum().backward()

    return run, 3 * 2.0 * 2500 * (256 * 128 + 128 * 128 + 128)


def track_heads_case():
    """PnPNet's tracking heads for one frame (bench/bench_track_heads.cpp): 50 detections, 50 tracks x T = 16."""
    def mlp(*widths):
        layers = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [torch.nn.Linear(a, b), torch.nn.ReLU()]
        return torch.nn.Sequential(*layers[:-1])

    merge, pair, unary = mlp(70, 128, 64), mlp(64 + 128 + 2, 128, 64, 1), mlp(64, 64, 1)
    refine, predict, lstm = mlp(128, 128, 9), mlp(128, 128, 12), torch.nn.LSTM(64, 128, batch_first=True)
    modules = [merge, pair, unary, refine, predict, lstm]
    bev = torch.randn(1, 64, 100, 100, requires_grad=True)
    det, way = torch.rand(1, 1, 50, 2) * 1.8 - 0.9, torch.rand(1, 1, 800, 2) * 1.8 - 0.9  # grid_sample coordinates
    det_v, way_v, disp = torch.randn(50, 6), torch.randn(800, 6), torch.randn(2500, 2)

    def run():
        for m in modules:
            m.zero_grad()
        bev.grad = None
        f = merge(torch.cat([F.grid_sample(bev, det, align_corners=False)[0, :, 0].t(), det_v], 1))  # [50, 64]
        w = merge(torch.cat([F.grid_sample(bev, way, align_corners=False)[0, :, 0].t(), way_v], 1)).reshape(50, 16, 64)
        _, (h, _) = lstm(w)
        h = h[0]  # [50, 128]
        pairs = torch.cat([f.repeat_interleave(50, 0), h.repeat(50, 1), disp], 1)  # [2500, 194]
        total = pair(pairs).sum() + unary(f).sum() + refine(h).sum() + predict(h).sum()
        total.backward()

    return run, 0.0  # small mixed ops: no GFLOP/s


class _Block(torch.nn.Module):
    """conv (no bias) -> GroupNorm -> optional ReLU, as pnpnet/backbone.h's ConvBlock."""
    def __init__(self, cin, cout, k, stride, relu, groups=8):
        super().__init__()
        self.conv = torch.nn.Conv2d(cin, cout, k, stride, k // 2, bias=False)
        self.norm = torch.nn.GroupNorm(groups, cout)
        self.relu = relu

    def forward(self, x):
        y = self.norm(self.conv(x))
        return F.relu(y) if self.relu else y


def _transform(scales, i, j):
    """T_ij of a cross-scale module: 3x3 (i == j), 1x1 (coarser j, upsampled after), or i - j
    stride-2 3x3 convs (finer j; ReLU between), as pnpnet/backbone.h's CrossScaleModule."""
    if j >= i:
        return _Block(scales[j], scales[i], 1 if j > i else 3, 1, False)
    return torch.nn.Sequential(*[_Block(scales[j], scales[i] if k + 1 == i else scales[j], 3, 2, k + 1 < i) for k in range(j, i)])


class _Backbone(torch.nn.Module):
    """The same network as pnpnet/backbone.h, on the dense occupancy grid."""
    def __init__(self, cin, stem, scales, out, modules=3):
        super().__init__()
        self.stem1 = torch.nn.Conv2d(cin, stem[0], 3, 2, 1)
        self.stem1_norm = torch.nn.GroupNorm(8, stem[0])
        self.stem2 = _Block(stem[0], stem[1], 3, 1, True)
        self.stem3 = _Block(stem[1], scales[0], 3, 2, True)
        self.down1 = _Block(scales[0], scales[1], 3, 2, True)
        self.down2 = _Block(scales[1], scales[2], 3, 2, True)
        self.cross = torch.nn.ModuleList([torch.nn.ModuleList([torch.nn.ModuleList([
            _transform(scales, i, j) for j in range(3)]) for i in range(3)]) for _ in range(modules)])
        self.laterals = torch.nn.ModuleList([torch.nn.Conv2d(scales[i], out, 1) for i in range(3)])
        self.fpn_out = _Block(out, out, 3, 1, True)

    def forward(self, x):
        return self.after_first(self.stem1(x))

    def after_first(self, x):
        """Everything after the first convolution, as Backbone::after_first."""
        x = self.stem2(F.relu(self.stem1_norm(x)))
        s = [self.stem3(x)]
        s.append(self.down1(s[0]))
        s.append(self.down2(s[1]))
        for m in self.cross:
            new = []
            for i in range(3):
                acc = s[i]
                for j in range(3):
                    t = m[i][j](s[j])
                    if j > i:
                        t = F.interpolate(t, scale_factor=2 ** (j - i), mode="nearest")
                    acc = acc + t
                new.append(F.relu(acc))
            s = new
        p = self.laterals[2](s[2])
        p = self.laterals[1](s[1]) + F.interpolate(p, scale_factor=2, mode="nearest")
        p = self.laterals[0](s[0]) + F.interpolate(p, scale_factor=2, mode="nearest")
        return self.fpn_out(p)


def backbone_case(which, backward, channels_last=False, after_first=False):
    # The grids and cell counts of bench/bench_configs.h: configs/synthetic_pnpnet.json, configs/nuscenes_det.json.
    side, cin, cells = (400, 160, 77000) if which == 0 else (640, 320, 130000)
    stem, scales, out = ((32, 32), (64, 64, 64), 64) if which == 0 else ((32, 64), (128, 128, 128), 128)
    net = _Backbone(cin, stem, scales, out)
    x = torch.zeros(1 * cin * side * side)
    x[torch.randint(0, cin * side * side, (cells,))] = 1.0
    x = x.view(1, cin, side, side)
    forward = net
    if after_first:  # the first layer's output shape, random
        x, forward = torch.randn(1, stem[0], side // 2, side // 2), net.after_first
    if channels_last:
        net = net.to(memory_format=torch.channels_last)
        x = x.contiguous(memory_format=torch.channels_last)

    def run():
        if backward:
            for p in net.parameters():
                p.grad = None
            forward(x).sum().backward()
        else:
            with torch.no_grad():
                forward(x)

    return run, 0.0


def norm_case(group):
    norm = torch.nn.GroupNorm(32, 128) if group else torch.nn.BatchNorm2d(128)
    x = torch.randn(1, 128, 160, 160, requires_grad=True)
    g = torch.randn(1, 128, 160, 160)

    def run():
        norm.zero_grad()
        x.grad = None
        norm(x).backward(g)

    return run, 0.0  # memory-bound: no GFLOP/s


# (case name, Google Benchmark name of ours (or a pair: NCHW, channels-last), PyTorch builder[,
# PyTorch builder in channels_last]): where a case has both memory formats, the faster of ours is
# compared with the faster of PyTorch's (oneDNN's blocked NHWC kernels are PyTorch's fastest CPU
# path for convolutions).
CASES = [
    ("gemm 1024x1024x1024", "BM_GemmOurs/1024/1024/1024/real_time", lambda: gemm_case(1024, 1024, 1024)),
    ("gemm M=128 K=1152 N=25600", "BM_GemmOurs/128/1152/25600/real_time", lambda: gemm_case(128, 1152, 25600)),
    ("conv3x3 64->128 160^2 s2 fwd+bwd", ("BM_Conv3x3ForwardBackward/64/128/160/2/real_time", "BM_Conv3x3ForwardBackwardNhwc/64/128/160/2/real_time"), lambda: conv_case(64, 128, 160, 2),
     lambda: conv_case(64, 128, 160, 2, channels_last=True)),
    ("conv3x3 128->128 80^2 s1 fwd+bwd", ("BM_Conv3x3ForwardBackward/128/128/80/1/real_time", "BM_Conv3x3ForwardBackwardNhwc/128/128/80/1/real_time"), lambda: conv_case(128, 128, 80, 1),
     lambda: conv_case(128, 128, 80, 1, channels_last=True)),
    ("conv3x3 64->128 160^2 s1 fwd+bwd", ("BM_Conv3x3ForwardBackward/64/128/160/1/real_time", "BM_Conv3x3ForwardBackwardNhwc/64/128/160/1/real_time"), lambda: conv_case(64, 128, 160, 1),
     lambda: conv_case(64, 128, 160, 1, channels_last=True)),
    ("conv3x3 128->128 40^2 s1 fwd+bwd", ("BM_Conv3x3ForwardBackward/128/128/40/1/real_time", "BM_Conv3x3ForwardBackwardNhwc/128/128/40/1/real_time"), lambda: conv_case(128, 128, 40, 1),
     lambda: conv_case(128, 128, 40, 1, channels_last=True)),
    ("LSTM 128->128 T=16 B=50 fwd+bwd", "BM_LSTMForwardBackward/real_time", lstm_case),
    ("MLP 256-128-128-1 x2500 fwd+bwd", "BM_MLPForwardBackward/real_time", mlp_case),
    ("tracking heads, one frame (50 x 50, T=16) fwd+bwd", "BM_TrackHeadsFrame/real_time", track_heads_case),
    ("GroupNorm(32) [1,128,160,160] fwd+bwd", "BM_NormForwardBackward/1/real_time", lambda: norm_case(True)),
    ("BatchNorm2d [1,128,160,160] fwd+bwd", "BM_NormForwardBackward/0/real_time", lambda: norm_case(False)),
    ("backbone synthetic config fwd", "BM_BackboneForward/0/real_time", lambda: backbone_case(0, False),
     lambda: backbone_case(0, False, channels_last=True)),
    ("backbone synthetic config fwd+bwd", "BM_BackboneForwardBackward/0/real_time", lambda: backbone_case(0, True),
     lambda: backbone_case(0, True, channels_last=True)),
    ("backbone nuScenes config fwd", "BM_BackboneForward/1/real_time", lambda: backbone_case(1, False),
     lambda: backbone_case(1, False, channels_last=True)),
    ("backbone nuScenes config fwd+bwd", "BM_BackboneForwardBackward/1/real_time", lambda: backbone_case(1, True),
     lambda: backbone_case(1, True, channels_last=True)),
    ("backbone synthetic config after the first layer fwd", "BM_BackboneAfterFirstForward/0/real_time",
     lambda: backbone_case(0, False, after_first=True), lambda: backbone_case(0, False, True, True)),
    ("backbone synthetic config after the first layer fwd+bwd", "BM_BackboneAfterFirstForwardBackward/0/real_time",
     lambda: backbone_case(0, True, after_first=True), lambda: backbone_case(0, True, True, True)),
    ("backbone nuScenes config after the first layer fwd", "BM_BackboneAfterFirstForward/1/real_time",
     lambda: backbone_case(1, False, after_first=True), lambda: backbone_case(1, False, True, True)),
    ("backbone nuScenes config after the first layer fwd+bwd", "BM_BackboneAfterFirstForwardBackward/1/real_time",
     lambda: backbone_case(1, True, after_first=True), lambda: backbone_case(1, True, True, True)),
    # A whole online frame (detect + track + forecast, bench/bench_online_frame.cpp): ours alone.
    ("online frame synthetic config (ours alone)", "BM_OnlineFrame/0/real_time", None),
    ("online frame nuScenes config (ours alone)", "BM_OnlineFrame/1/real_time", None),
]


def time_torch(fn, min_seconds=0.4):
    fn()  # warm-up (allocations, oneDNN primitive creation)
    times = []
    start = time.perf_counter()
    while time.perf_counter() - start < min_seconds or len(times) < 3:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def time_ours(bench, name, min_seconds=0.4):
    out = subprocess.run(
        [bench, f"--benchmark_filter=^{name}$", "--benchmark_format=json", f"--benchmark_min_time={min_seconds}",
         "--benchmark_repetitions=3", "--benchmark_report_aggregates_only=true"],
        check=True, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": str(THREADS)}).stdout
    rows = [r for r in json.loads(out)["benchmarks"] if r.get("aggregate_name") == "median"]
    if not rows:
        sys.exit(f"bench_vs_torch: {bench} has no benchmark named {name}; rebuild it (cmake --build build)")
    row = rows[0]
    scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[row["time_unit"]]
    return row["real_time"] * scale


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON object per case")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--bench", default=os.path.join(os.path.dirname(__file__), "..", "build", "bin", "pnp_bench"))
    parser.add_argument("--filter", default="", help="only cases whose name contains this")
    args = parser.parse_args()
    if not os.path.exists(args.bench):
        sys.exit(f"bench_vs_torch: {args.bench} not found; build first: cmake -S . -B build && cmake --build build")

    torch.set_num_threads(THREADS)
    torch.manual_seed(0)
    cases = [c for c in CASES if args.filter in c[0]]
    built = {c[0]: c[2]() if c[2] else None for c in cases}  # None: ours alone (no PyTorch counterpart)
    built_nhwc = {c[0]: c[3]() for c in cases if len(c) > 3}
    print(json.dumps({"machine": {"cpus": os.cpu_count(), "threads": THREADS, "torch": torch.__version__,
                                  "torch_threads": torch.get_num_threads(),
                                  "ours_threads": THREADS,
                                  "removed_env": ["OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"],
                                  "rounds": args.rounds}}), file=sys.stderr)
    ours = {c[0]: [] for c in cases}
    ours_nhwc = {c[0]: [] for c in cases if isinstance(c[1], tuple)}
    theirs = {c[0]: [] for c in cases}
    theirs_nhwc = {name: [] for name in built_nhwc}
    for _ in range(args.rounds):
        for c in cases:
            name, bench_name = c[0], c[1]
            if built[name]:
                theirs[name].append(time_torch(built[name][0]))
            if name in built_nhwc:
                theirs_nhwc[name].append(time_torch(built_nhwc[name][0]))
            time.sleep(0.05)  # let PyTorch's OpenMP threads stop spinning
            if isinstance(bench_name, tuple):
                ours[name].append(time_ours(args.bench, bench_name[0]))
                ours_nhwc[name].append(time_ours(args.bench, bench_name[1]))
            else:
                ours[name].append(time_ours(args.bench, bench_name))
    rows = []
    for c in cases:
        name = c[0]
        o = statistics.median(ours[name])
        row = {"case": name}
        if name in ours_nhwc:  # ours in both formats: the faster counts
            o_nhwc = statistics.median(ours_nhwc[name])
            row.update({"ours_nchw_ms": round(o, 3), "ours_channels_last_ms": round(o_nhwc, 3),
                        "ours_format": "channels_last" if o_nhwc < o else "nchw"})
            o = min(o, o_nhwc)
        row["ours_ms"] = round(o, 3)
        if not built[name]:
            rows.append(row)
            continue
        flops = built[name][1]
        t = statistics.median(theirs[name])
        if name in built_nhwc:  # compared with PyTorch's faster memory format
            t_nhwc = statistics.median(theirs_nhwc[name])
            row.update({"torch_nchw_ms": round(t, 3), "torch_channels_last_ms": round(t_nhwc, 3),
                        "torch_format": "channels_last" if t_nhwc < t else "nchw"})
            t = min(t, t_nhwc)
        row.update({"torch_ms": round(t, 3), "ratio": round(t / o, 3)})
        if flops:
            row.update({"ours_gflops": round(flops / o * 1e-6, 1), "torch_gflops": round(flops / t * 1e-6, 1)})
        rows.append(row)
    if args.json:
        for r in rows:
            print(json.dumps(r))
    else:
        print(f"{'case':36s} {'ours ms':>9s} {'torch ms':>9s} {'ratio':>6s} {'ours GF/s':>10s} {'torch GF/s':>10s}")
        for r in rows:
            if "torch_ms" not in r:
                print(f"{r['case']:36s} {r['ours_ms']:9.2f}")
                continue
            print(f"{r['case']:36s} {r['ours_ms']:9.2f} {r['torch_ms']:9.2f} {r['ratio']:6.2f} "
                  f"{r.get('ours_gflops', float('nan')):10.1f} {r.get('torch_gflops', float('nan')):10.1f}")


if __name__ == "__main__":
    main()
