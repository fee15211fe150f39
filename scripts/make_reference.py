#!/usr/bin/python3
"""Generate PyTorch reference values for the PnPNet-C++ op tests.

The C++ tests compare our forward and backward passes against these values in
double precision (1e-10 relative), so every tensor here is float64 and the
random draws are seeded: running the script twice gives identical files.

Run from the repository root with Debian's Python (it has torch installed):

    /usr/bin/python3 scripts/make_reference.py

It writes tests/data/reference_{conv2d,pool,sample,loss,layers,optim}.json.
Those files are committed, so building and running the C++ tests never needs
Python or torch.

Bit-for-bit reproducibility depends on the BLAS torch loads: OpenBLAS picks
CPU-specific kernels and gives different last bits than the reference (netlib)
BLAS the committed files were made with. So when Debian's netlib BLAS is
installed the script re-executes itself with it first on LD_LIBRARY_PATH (set
PNP_REF_KEEP_BLAS=1 to skip that).

Gradient convention for every case: a standard-normal cotangent `grad_out` of
the output's shape is drawn, `(out * grad_out).sum().backward()` is run and
`grad_<input>` is stored for each differentiable input.
"""

import json
import os
import sys

_NETLIB_BLAS_DIR = "/usr/lib/x86_64-linux-gnu/blas"
if (__name__ == "__main__" and not os.environ.get("PNP_REF_KEEP_BLAS")
        and os.path.isfile(os.path.join(_NETLIB_BLAS_DIR, "libblas.so.3"))):
    _paths = [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(":") if p]
    if not _paths or _paths[0] != _NETLIB_BLAS_DIR:
        _env = dict(os.environ,
                    LD_LIBRARY_PATH=":".join([_NETLIB_BLAS_DIR] + _paths))
        os.execve(sys.executable, [sys.executable] + sys.argv, _env)

import torch
import torch.nn.functional as F

DTYPE = torch.float64
OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data")

_DTYPE_NAMES = {torch.float64: "float64", torch.int64: "int64", torch.uint8: "uint8"}


# ----------------------------------------------------------------------------
# Helpers
# ----------------------------------------------------------------------------

def randn(*shape):
    return torch.randn(*shape, dtype=DTYPE)


def leaf(t):
    """Detached copy of t that requires grad (a leaf of the autograd graph)."""
    return t.detach().clone().requires_grad_(True)


def encode(t):
    t = t.detach()
    if t.dtype not in _DTYPE_NAMES:
        raise ValueError("unsupported dtype %s" % t.dtype)
    return {"shape": list(t.shape), "dtype": _DTYPE_NAMES[t.dtype],
            "data": t.reshape(-1).tolist()}


def backward_with_random_cotangent(out):
    """Draw grad_out ~ N(0, 1) with out's shape and backpropagate it."""
    grad_out = torch.randn(out.shape, dtype=DTYPE)
    (out * grad_out).sum().backward()
    return grad_out


def make_case(op, name, attrs, inputs, out, grad_out, grads):
    """inputs / grads: ordered dicts name -> tensor (grads keyed by input name)."""
    tensors = {k: encode(v) for k, v in inputs.items()}
    tensors["out"] = encode(out)
    tensors["grad_out"] = encode(grad_out)
    for k, g in grads.items():
        tensors["grad_" + k] = encode(g)
    return {"op": op, "name": name, "attrs": attrs, "tensors": tensors}


def write_file(filename, description, cases):
    names = [c["name"] for c in cases]
    assert len(names) == len(set(names)), "case names must be unique"
    doc = {"format": "pnp-reference", "version": 1,
           "generator": "scripts/make_reference.py",
           "torch_version": torch.__version__,
           "description": description, "cases": cases}
    path = os.path.normpath(os.path.join(OUT_DIR, filename))
    with open(path, "w") as f:
        json.dump(doc, f, indent=None, separators=(",", ":"))
        f.write("\n")
    print("%-28s %7d bytes  %d cases" % (filename, os.path.getsize(path), len(cases)))


# ----------------------------------------------------------------------------
# conv2d
# ----------------------------------------------------------------------------

def conv2d_case(name, x_shape, w_shape, stride=(1, 1), padding=(0, 0),
                dilation=(1, 1), groups=1, has_bias=True):
    x = leaf(randn(*x_shape))
    w = leaf(randn(*w_shape))
    inputs = {"x": x, "weight": w}
    b = None
    if has_bias:
        b = leaf(randn(w_shape[0]))
        inputs["bias"] = b
    out = F.conv2d(x, w, b, stride=stride, padding=padding,
                   dilation=dilation, groups=groups)
    grad_out = backward_with_random_cotangent(out)
    grads = {k: v.grad for k, v in inputs.items()}
    attrs = {"stride": list(stride), "padding": list(padding),
             "dilation": list(dilation), "groups": groups, "has_bias": has_bias}
    return make_case("conv2d", name, attrs, inputs, out, grad_out, grads)


def conv2d_cases():
    return [
        conv2d_case("k3_s1_p1", (1, 3, 6, 6), (4, 3, 3, 3), padding=(1, 1)),
        conv2d_case("k3_s2_p1_odd_7x9", (1, 2, 7, 9), (3, 2, 3, 3),
                    stride=(2, 2), padding=(1, 1)),
        conv2d_case("k3_s2_p0_even_8x8", (1, 3, 8, 8), (2, 3, 3, 3), stride=(2, 2)),
        conv2d_case("k1_s1", (1, 4, 5, 5), (3, 4, 1, 1)),
        conv2d_case("k1_s2", (1, 3, 6, 7), (5, 3, 1, 1), stride=(2, 2)),
        conv2d_case("k3_s1_p1_batch2", (2, 3, 6, 5), (4, 3, 3, 3), padding=(1, 1)),
        conv2d_case("k3_dilation2_p2", (1, 2, 8, 8), (3, 2, 3, 3),
                    padding=(2, 2), dilation=(2, 2)),
        conv2d_case("k3_p1_groups2", (1, 4, 6, 6), (6, 2, 3, 3),
                    padding=(1, 1), groups=2),
        conv2d_case("k3_p1_no_bias", (1, 3, 6, 6), (2, 3, 3, 3),
                    padding=(1, 1), has_bias=False),
        conv2d_case("k3_stride2x1_pad1x0", (1, 2, 7, 6), (3, 2, 3, 3),
                    stride=(2, 1), padding=(1, 0)),
        conv2d_case("k5_s1_p2", (1, 2, 7, 7), (3, 2, 5, 5), padding=(2, 2)),
    ]


# ----------------------------------------------------------------------------
# Pooling and upsampling
# ----------------------------------------------------------------------------

def max_pool_case(name, x_shape, k, s, p):
    # Continuous random values: ties have probability zero.
    x = leaf(randn(*x_shape))
    out = F.max_pool2d(x, kernel_size=k, stride=s, padding=p)
    grad_out = backward_with_random_cotangent(out)
    return make_case("max_pool2d", name, {"kernel": k, "stride": s, "padding": p},
                     {"x": x}, out, grad_out, {"x": x.grad})


def upsample_nearest_case(name, x_shape, f):
    x = leaf(randn(*x_shape))
    out = F.interpolate(x, scale_factor=f, mode="nearest")
    # Sanity check: nearest with an integer factor is plain pixel replication.
    expected = x.repeat_interleave(f, dim=2).repeat_interleave(f, dim=3)
    assert torch.equal(out, expected)
    grad_out = backward_with_random_cotangent(out)
    return make_case("upsample_nearest", name, {"factor": f},
                     {"x": x}, out, grad_out, {"x": x.grad})


def upsample_bilinear_case(name, x_shape, f, align_corners):
    x = leaf(randn(*x_shape))
    out = F.interpolate(x, scale_factor=f, mode="bilinear",
                        align_corners=align_corners)
    grad_out = backward_with_random_cotangent(out)
    return make_case("upsample_bilinear", name,
                     {"factor": f, "align_corners": align_corners},
                     {"x": x}, out, grad_out, {"x": x.grad})


def pool_cases():
    return [
        max_pool_case("k2_s2", (1, 2, 6, 8), 2, 2, 0),
        max_pool_case("k3_s2_p1_odd_7x9", (1, 2, 7, 9), 3, 2, 1),
        max_pool_case("k3_s1_p1", (1, 2, 5, 6), 3, 1, 1),
        max_pool_case("k2_s2_batch2", (2, 3, 4, 6), 2, 2, 0),
        upsample_nearest_case("nearest_f2", (1, 2, 3, 4), 2),
        upsample_nearest_case("nearest_f3", (1, 2, 3, 3), 3),
        upsample_bilinear_case("bilinear_f2", (1, 2, 3, 4), 2, False),
        upsample_bilinear_case("bilinear_f2_align_corners", (1, 2, 3, 4), 2, True),
        upsample_bilinear_case("bilinear_f4", (1, 1, 3, 3), 4, False),
        upsample_bilinear_case("bilinear_f2_batch2_c3", (2, 3, 3, 3), 2, False),
    ]


# ----------------------------------------------------------------------------
# Bilinear sampling of a [C, H, W] map at (u, v) = (column, row) points
# ----------------------------------------------------------------------------

SAMPLE_CONVENTION = ("u=column, v=row, pixel centres at integers, zeros outside; "
                     "grid_sample align_corners=True")


def bilinear_sample_case(name, C, H, W, points):
    # W-1 and H-1 must be powers of two so that the normalisation below is
    # exact and integer points stay exactly on cell borders.
    for n in (W - 1, H - 1):
        assert n > 0 and n & (n - 1) == 0, "W-1 and H-1 must be powers of two"
    fmap = leaf(randn(C, H, W))
    pts = leaf(torch.as_tensor(points, dtype=DTYPE))
    K = pts.shape[0]
    gx = 2.0 * pts[:, 0] / (W - 1) - 1.0
    gy = 2.0 * pts[:, 1] / (H - 1) - 1.0
    grid = torch.stack([gx, gy], dim=-1).reshape(1, 1, K, 2)
    sampled = F.grid_sample(fmap[None], grid, mode="bilinear",
                            padding_mode="zeros", align_corners=True)
    out = sampled.reshape(C, K).t()  # [1, C, 1, K] -> [K, C]
    grad_out = backward_with_random_cotangent(out)
    return make_case("bilinear_sample", name, {"convention": SAMPLE_CONVENTION},
                     {"map": fmap, "points": pts}, out, grad_out,
                     {"map": fmap.grad, "points": pts.grad})


def sample_cases():
    # (a) random interior points; fractional parts away from the cell borders.
    H, W, K = 5, 9, 12
    cell = torch.stack([torch.randint(0, W - 1, (K,)), torch.randint(0, H - 1, (K,))], 1)
    frac = 0.05 + 0.9 * torch.rand(K, 2, dtype=DTYPE)
    interior = (cell.to(DTYPE) + frac).tolist()

    # (b) points exactly on integer coordinates: borders, corners, map edges.
    integer = [[0, 0], [W - 1, 0], [0, H - 1], [W - 1, H - 1],
               [3, 2], [W - 1, 2], [4, H - 1], [0, 1],
               [5, 0], [2, 3], [7.5, 1], [1, 2.25]]

    # (c) outside and partially outside a 17 x 9 map.
    H2, W2 = 9, 17
    outside = [[-0.5, 2.3], [W2 - 0.5, 3.7], [4.2, -1.25], [W2 + 3, 4],
               [-3.0, -3.0], [5.5, H2 - 0.5], [-0.25, -0.75],
               [W2 - 0.7, H2 - 0.4], [8.1, H2 + 2], [-0.6, 6.5],
               [W2 - 1, -0.3], [12.3, H2 - 1]]

    return [
        bilinear_sample_case("interior_fractional", 3, H, W, interior),
        bilinear_sample_case("integer_coordinates", 3, H, W, integer),
        bilinear_sample_case("outside_and_partial", 3, H2, W2, outside),
    ]


# ----------------------------------------------------------------------------
# Losses
# ----------------------------------------------------------------------------

def smooth_l1_case(name, shape, beta, reduction):
    pred = randn(*shape)
    target = randn(*shape)
    # Keep |pred - target| at least 1e-3 away from beta (the kink of the loss).
    while True:
        bad = ((pred - target).abs() - beta).abs() < 1e-3
        if not bad.any():
            break
        pred[bad] = randn(int(bad.sum()))
    pred = leaf(pred)
    out = F.smooth_l1_loss(pred, target, beta=beta, reduction=reduction)
    grad_out = backward_with_random_cotangent(out)
    return make_case("smooth_l1", name, {"beta": beta, "reduction": reduction},
                     {"pred": pred, "target": target}, out, grad_out,
                     {"pred": pred.grad})


def bce_with_logits_case(name, n, reduction, plain=False):
    logits = 3.0 * randn(n)
    logits[0], logits[1], logits[2] = 30.0, -30.0, 29.5
    targets = (torch.rand(n, dtype=DTYPE) < 0.5).to(DTYPE)
    soft = torch.arange(n) % 3 == 0
    targets[soft] = torch.rand(int(soft.sum()), dtype=DTYPE)
    targets[1] = 1.0  # large negative logit with a positive target: big loss
    if plain:
        weights = torch.ones(n, dtype=DTYPE)
        mask = torch.ones(n, dtype=torch.uint8)
    else:
        weights = 0.5 + torch.rand(n, dtype=DTYPE)
        mask = (torch.rand(n) < 0.7).to(torch.uint8)
        mask[:2] = 1
        mask[3] = 0
    logits = leaf(logits)
    w = weights * mask.to(DTYPE)
    if reduction == "none":
        out = F.binary_cross_entropy_with_logits(logits, targets, weight=w,
                                                 reduction="none")
    else:
        out = F.binary_cross_entropy_with_logits(logits, targets, weight=w,
                                                 reduction="sum")
        if reduction == "mean":
            out = out / mask.to(DTYPE).sum()
    grad_out = backward_with_random_cotangent(out)
    return make_case("bce_with_logits", name, {"reduction": reduction},
                     {"logits": logits, "targets": targets, "weights": weights,
                      "mask": mask}, out, grad_out, {"logits": logits.grad})


def softmax_cross_entropy_case(name, n, c, reduction):
    logits = leaf(2.0 * randn(n, c))
    labels = torch.randint(0, c, (n,), dtype=torch.int64)
    labels[1] = -100
    labels[n - 2] = -100
    out = F.cross_entropy(logits, labels, ignore_index=-100, reduction=reduction)
    grad_out = backward_with_random_cotangent(out)
    return make_case("softmax_cross_entropy", name,
                     {"ignore_index": -100, "reduction": reduction},
                     {"logits": logits, "labels": labels}, out, grad_out,
                     {"logits": logits.grad})


def max_margin_case(name, shape, num_pairs, margin):
    numel = torch.Size(shape).numel()
    first = torch.randint(0, numel, (num_pairs,))
    second = (first + torch.randint(1, numel, (num_pairs,))) % numel  # != first
    pairs = torch.stack([first, second], 1).to(torch.int64)
    scores = randn(*shape)
    # Keep every hinge argument m - (s_i - s_j) at least 1e-3 away from 0.
    while True:
        flat = scores.reshape(-1)
        arg = margin - (flat[pairs[:, 0]] - flat[pairs[:, 1]])
        if not (arg.abs() < 1e-3).any():
            break
        scores = randn(*shape)
    scores = leaf(scores)
    flat = scores.reshape(-1)
    out = F.relu(margin - (flat[pairs[:, 0]] - flat[pairs[:, 1]])).mean()
    grad_out = backward_with_random_cotangent(out)
    return make_case("max_margin", name, {"margin": margin},
                     {"scores": scores, "pairs": pairs}, out, grad_out,
                     {"scores": scores.grad})


def loss_cases():
    return [
        smooth_l1_case("smooth_l1_beta1_mean", (10,), 1.0, "mean"),
        smooth_l1_case("smooth_l1_beta0.5_sum", (10,), 0.5, "sum"),
        smooth_l1_case("smooth_l1_beta0.2_none", (10,), 0.2, "none"),
        smooth_l1_case("smooth_l1_beta1_mean_3x4", (3, 4), 1.0, "mean"),
        bce_with_logits_case("bce_mean_weights_mask", 12, "mean"),
        bce_with_logits_case("bce_sum_weights_mask", 12, "sum"),
        bce_with_logits_case("bce_none_weights_mask", 12, "none"),
        bce_with_logits_case("bce_mean_all_ones", 12, "mean", plain=True),
        softmax_cross_entropy_case("ce_mean", 6, 5, "mean"),
        softmax_cross_entropy_case("ce_sum", 6, 5, "sum"),
        softmax_cross_entropy_case("ce_none", 6, 5, "none"),
        max_margin_case("max_margin_0.2", (4, 5), 15, 0.2),
        max_margin_case("max_margin_1.0", (4, 5), 15, 1.0),
    ]


# ----------------------------------------------------------------------------
# Layers (nn.Module forward/backward with parameters and buffers)
# ----------------------------------------------------------------------------
#
# Tensor naming: module parameters "param.<state_dict key>", their gradients
# "grad.<state_dict key>", buffers "buffer.<state_dict key>", the input "x" and
# its gradient "grad_x".

class _Float64Default:
    """Context manager: modules built inside it get float64 parameters."""

    def __enter__(self):
        self._old = torch.get_default_dtype()
        torch.set_default_dtype(DTYPE)

    def __exit__(self, *exc):
        torch.set_default_dtype(self._old)


def module_case(op, name, attrs, module, x, out, grad_out, extra=None):
    """Tensors in the order x, param.*, [extra], out, grad_out, grad_x, grad.*."""
    tensors = {"x": encode(x)}
    for k, p in module.named_parameters():
        tensors["param." + k] = encode(p)
    for k, v in (extra or {}).items():
        tensors[k] = encode(v)
    tensors["out"] = encode(out)
    tensors["grad_out"] = encode(grad_out)
    tensors["grad_x"] = encode(x.grad)
    for k, p in module.named_parameters():
        tensors["grad." + k] = encode(p.grad)
    return {"op": op, "name": name, "attrs": attrs, "tensors": tensors}


def linear_case(name, in_features, out_features, batch, bias=True):
    with _Float64Default():
        module = torch.nn.Linear(in_features, out_features, bias=bias)
    x = leaf(randn(batch, in_features))
    out = module(x)
    grad_out = backward_with_random_cotangent(out)
    attrs = {"in": in_features, "out": out_features, "bias": bias}
    return module_case("linear", name, attrs, module, x, out, grad_out)


class MLP(torch.nn.Module):
    """Linear layers fc0, fc1, ... with an activation between consecutive ones
    (none after the last): state_dict keys fc0.weight, fc0.bias, ..."""

    def __init__(self, widths, activation):
        super().__init__()
        self.num_layers = len(widths) - 1
        for i in range(self.num_layers):
            setattr(self, "fc%d" % i, torch.nn.Linear(widths[i], widths[i + 1]))
        self.activation = activation

    def act(self, t):
        if self.activation == "relu":
            return F.relu(t)
        if self.activation == "leaky_relu":
            return F.leaky_relu(t, negative_slope=0.01)
        raise ValueError(self.activation)

    def forward(self, x, pre_activations=None):
        for i in range(self.num_layers):
            x = getattr(self, "fc%d" % i)(x)
            if i + 1 < self.num_layers:
                if pre_activations is not None:
                    pre_activations.append(x.detach())
                x = self.act(x)
        return x


def mlp_case(name, widths, activation, batch):
    with _Float64Default():
        module = MLP(widths, activation)
    # Keep every pre-activation at least 1e-3 away from the kink at 0.
    while True:
        x = randn(batch, widths[0])
        pre = []
        with torch.no_grad():
            module(x, pre)
        if not any((p.abs() < 1e-3).any() for p in pre):
            break
    x = leaf(x)
    out = module(x)
    grad_out = backward_with_random_cotangent(out)
    attrs = {"widths": list(widths), "activation": activation}
    if activation == "leaky_relu":
        attrs["negative_slope"] = 0.01
    return module_case("mlp", name, attrs, module, x, out, grad_out)


def conv2d_layer_case(name, x_shape, cin, cout, kernel, stride, padding):
    with _Float64Default():
        module = torch.nn.Conv2d(cin, cout, kernel, stride=stride, padding=padding)
    x = leaf(randn(*x_shape))
    out = module(x)
    grad_out = backward_with_random_cotangent(out)
    attrs = {"in": cin, "out": cout, "kernel": kernel, "stride": stride,
             "padding": padding}
    return module_case("conv2d_layer", name, attrs, module, x, out, grad_out)


def batchnorm2d_case(mode, x_shape, eps=1e-5, momentum=0.1):
    C = x_shape[1]
    with _Float64Default():
        module = torch.nn.BatchNorm2d(C, eps=eps, momentum=momentum)
    with torch.no_grad():
        module.weight.copy_(0.5 + torch.rand(C, dtype=DTYPE))
        module.bias.copy_(randn(C))
        module.running_mean.copy_(randn(C))
        module.running_var.copy_(0.5 + torch.rand(C, dtype=DTYPE))
    mean_before = module.running_mean.clone()
    var_before = module.running_var.clone()
    module.train(mode == "train")
    x = leaf(randn(*x_shape))
    out = module(x)
    grad_out = backward_with_random_cotangent(out)
    if mode == "train":
        # Running stats use the UNBIASED batch variance (the output the biased one).
        xd = x.detach()
        n = xd.numel() // C
        bm = xd.mean(dim=(0, 2, 3))
        bv = xd.var(dim=(0, 2, 3), unbiased=True)
        assert n > 1
        assert torch.allclose(module.running_mean,
                              (1 - momentum) * mean_before + momentum * bm,
                              rtol=0, atol=1e-14)
        assert torch.allclose(module.running_var,
                              (1 - momentum) * var_before + momentum * bv,
                              rtol=0, atol=1e-14)
    else:
        assert torch.equal(module.running_mean, mean_before)
        assert torch.equal(module.running_var, var_before)
    extra = {"buffer.running_mean_before": mean_before,
             "buffer.running_var_before": var_before,
             "buffer.running_mean": module.running_mean,
             "buffer.running_var": module.running_var}
    attrs = {"mode": mode, "eps": eps, "momentum": momentum}
    return module_case("batchnorm2d", mode, attrs, module, x, out, grad_out, extra)


def groupnorm_case(name, groups, x_shape, eps=1e-5):
    C = x_shape[1]
    with _Float64Default():
        module = torch.nn.GroupNorm(groups, C, eps=eps)
    with torch.no_grad():
        module.weight.copy_(0.5 + torch.rand(C, dtype=DTYPE))
        module.bias.copy_(randn(C))
    x = leaf(randn(*x_shape))
    out = module(x)
    grad_out = backward_with_random_cotangent(out)
    attrs = {"groups": groups, "channels": C, "eps": eps}
    return module_case("groupnorm", name, attrs, module, x, out, grad_out)


def _lstm_module(input_size, hidden_size):
    with _Float64Default():
        module = torch.nn.LSTM(input_size=input_size, hidden_size=hidden_size,
                               num_layers=1, batch_first=True)
    with torch.no_grad():
        for p in module.parameters():
            p.uniform_(-0.5, 0.5)
    return module


def _lstm_tensors(module, x, lengths, outputs, cotangents):
    tensors = {"x": encode(x), "lengths": encode(lengths)}
    for k, p in module.named_parameters():
        tensors["param." + k] = encode(p)
    for k, v in outputs.items():
        tensors[k] = encode(v)
    for k, v in cotangents.items():
        tensors[k] = encode(v)
    tensors["grad_x"] = encode(x.grad)
    for k, p in module.named_parameters():
        tensors["grad." + k] = encode(p.grad)
    return tensors


def lstm_packed_case(name, input_size, hidden_size, lengths, T):
    module = _lstm_module(input_size, hidden_size)
    B = len(lengths)
    lengths = torch.tensor(lengths, dtype=torch.int64)
    x = leaf(randn(B, T, input_size))
    packed = torch.nn.utils.rnn.pack_padded_sequence(
        x, lengths, batch_first=True, enforce_sorted=False)
    packed_out, (h_n, c_n) = module(packed)
    out, out_lengths = torch.nn.utils.rnn.pad_packed_sequence(
        packed_out, batch_first=True, total_length=T)
    assert torch.equal(out_lengths, lengths)
    h_last = h_n[0]
    for b in range(B):
        L = int(lengths[b])
        assert torch.equal(out[b, L - 1], h_last[b])
        assert not out[b, L:].any()
    grad_out = randn(*out.shape)
    grad_h_last = randn(*h_last.shape)
    ((out * grad_out).sum() + (h_last * grad_h_last).sum()).backward()
    tensors = _lstm_tensors(module, x, lengths,
                            {"out": out, "h_last": h_last},
                            {"grad_out": grad_out, "grad_h_last": grad_h_last})
    attrs = {"input_size": input_size, "hidden_size": hidden_size,
             "gate_order": "i,f,g,o", "packed": True}
    return {"op": "lstm", "name": name, "attrs": attrs, "tensors": tensors}


def lstm_full_case(name, input_size, hidden_size, B, T):
    module = _lstm_module(input_size, hidden_size)
    lengths = torch.full((B,), T, dtype=torch.int64)
    x = leaf(randn(B, T, input_size))
    out, (h_n, c_n) = module(x)
    h_last, c_last = h_n[0], c_n[0]
    assert torch.equal(out[:, T - 1], h_last)
    grad_out = randn(*out.shape)
    grad_h_last = randn(*h_last.shape)
    grad_c_last = randn(*c_last.shape)
    ((out * grad_out).sum() + (h_last * grad_h_last).sum()
     + (c_last * grad_c_last).sum()).backward()
    tensors = _lstm_tensors(module, x, lengths,
                            {"out": out, "h_last": h_last, "c_last": c_last},
                            {"grad_out": grad_out, "grad_h_last": grad_h_last,
                             "grad_c_last": grad_c_last})
    attrs = {"input_size": input_size, "hidden_size": hidden_size,
             "gate_order": "i,f,g,o", "packed": False}
    return {"op": "lstm", "name": name, "attrs": attrs, "tensors": tensors}


def layer_cases():
    torch.manual_seed(1)
    return [
        linear_case("linear_5_3", 5, 3, 4),
        linear_case("linear_5_3_no_bias", 5, 3, 4, bias=False),
        mlp_case("mlp_relu_6_8_8_1", [6, 8, 8, 1], "relu", 5),
        mlp_case("mlp_leaky_relu_4_7_3", [4, 7, 3], "leaky_relu", 5),
        conv2d_layer_case("conv2d_3_4_k3_s2_p1", (2, 3, 7, 7), 3, 4, 3, 2, 1),
        batchnorm2d_case("train", (2, 3, 4, 5)),
        batchnorm2d_case("eval", (2, 3, 4, 5)),
        groupnorm_case("groupnorm_g2_c4", 2, (2, 4, 3, 3)),
        groupnorm_case("groupnorm_g1_c3", 1, (1, 3, 2, 5)),
        lstm_packed_case("lstm_packed_lengths_5_2_4", 3, 4, [5, 2, 4], 5),
        lstm_full_case("lstm_full_length_unpacked", 2, 3, 2, 4),
    ]


# ----------------------------------------------------------------------------
# Optimizers: 100-step trajectories on a fixed least-squares problem
# ----------------------------------------------------------------------------

OPTIM_STEPS = 100


def optim_problem():
    torch.manual_seed(2)
    return {"init.w": randn(3, 4), "init.b": randn(4),
            "x": randn(5, 3), "y": randn(5, 4)}


def optim_case(name, problem, make_opt, attrs, max_norm=None, lr_at=None):
    w = leaf(problem["init.w"])
    b = leaf(problem["init.b"])
    x, y = problem["x"], problem["y"]
    opt = make_opt([w, b])
    traj_w, traj_b, losses, norms, lrs = [], [], [], [], []
    for step in range(OPTIM_STEPS):
        if lr_at is not None:
            for group in opt.param_groups:
                group["lr"] = lr_at(step)
        lrs.append(opt.param_groups[0]["lr"])
        opt.zero_grad()
        loss = ((x @ w + b - y) ** 2).mean()
        loss.backward()
        if max_norm is not None:
            norms.append(torch.nn.utils.clip_grad_norm_([w, b], max_norm=max_norm))
        opt.step()
        losses.append(loss.detach())
        traj_w.append(w.detach().clone())
        traj_b.append(b.detach().clone())
    tensors = {k: encode(v) for k, v in problem.items()}
    tensors["traj.w"] = encode(torch.stack(traj_w))
    tensors["traj.b"] = encode(torch.stack(traj_b))
    tensors["loss"] = encode(torch.stack(losses))
    if max_norm is not None:
        tensors["grad_norm"] = encode(torch.stack([n.detach() for n in norms]))
        tensors["lr"] = encode(torch.tensor(lrs, dtype=DTYPE))
    return {"op": "optimizer", "name": name, "attrs": attrs, "tensors": tensors}


def _adam(lr, betas=(0.9, 0.999), eps=1e-8, weight_decay=0.0):
    attrs = {"type": "adam", "lr": lr, "betas": list(betas), "eps": eps,
             "weight_decay": weight_decay, "amsgrad": False}
    make = lambda params: torch.optim.Adam(params, lr=lr, betas=betas, eps=eps,
                                           weight_decay=weight_decay,
                                           amsgrad=False, foreach=False)
    return make, attrs


def _sgd(lr, momentum, dampening=0.0, weight_decay=0.0, nesterov=False):
    attrs = {"type": "sgd", "lr": lr, "momentum": momentum,
             "dampening": dampening, "weight_decay": weight_decay,
             "nesterov": nesterov}
    make = lambda params: torch.optim.SGD(params, lr=lr, momentum=momentum,
                                          dampening=dampening,
                                          weight_decay=weight_decay,
                                          nesterov=nesterov, foreach=False)
    return make, attrs


def optim_cases():
    problem = optim_problem()
    cases = []
    for name, (make, attrs) in [
            ("adam", _adam(0.01, (0.9, 0.999), 1e-8, 0.0)),
            ("adam_weight_decay", _adam(0.05, (0.8, 0.99), 1e-6, 0.01)),
            ("sgd_momentum", _sgd(0.05, 0.9, 0.0, 0.0, False)),
            ("sgd_nesterov_wd", _sgd(0.02, 0.8, 0.0, 0.001, True))]:
        cases.append(optim_case(name, problem, make, attrs))
    make, attrs = _adam(0.02)
    milestones, gamma = [70, 90], 0.1
    attrs.update({"max_norm": 0.5, "milestones": milestones, "gamma": gamma,
                  "clip_eps": 1e-6})

    def lr_at(step):
        lr = 0.02
        for m in milestones:
            if step >= m:
                lr *= gamma
        return lr
    cases.append(optim_case("adam_clip_step_decay", problem, make, attrs,
                            max_norm=0.5, lr_at=lr_at))
    return cases


# ----------------------------------------------------------------------------

def _loaded_blas():
    try:
        with open("/proc/self/maps") as f:
            libs = {line.split()[-1] for line in f if "blas" in line}
    except OSError:
        return "unknown"
    return ", ".join(sorted(libs)) or "none"


def main():
    blas = _loaded_blas()
    print("BLAS: %s" % blas)
    if os.path.join(_NETLIB_BLAS_DIR, "libblas.so") not in blas:
        print("warning: netlib BLAS is not loaded; outputs may differ in the last "
              "bits from the committed files (made with it)", file=sys.stderr)
    torch.manual_seed(0)
    torch.use_deterministic_algorithms(True)
    os.makedirs(OUT_DIR, exist_ok=True)
    write_file("reference_conv2d.json",
               "torch.nn.functional.conv2d forward/backward, NCHW, float64",
               conv2d_cases())
    write_file("reference_pool.json",
               "max_pool2d, nearest and bilinear upsampling forward/backward, float64",
               pool_cases())
    write_file("reference_sample.json",
               "bilinear sampling of a [C,H,W] map at (u,v) points via grid_sample, float64",
               sample_cases())
    write_file("reference_loss.json",
               "smooth_l1, bce_with_logits, softmax_cross_entropy, max_margin losses, float64",
               loss_cases())
    # The files below re-seed themselves, so they do not depend on the above.
    write_file("reference_layers.json",
               "nn.Linear, MLP, nn.Conv2d, BatchNorm2d, GroupNorm, LSTM modules "
               "forward/backward with parameters/buffers, float64",
               layer_cases())
    write_file("reference_optim.json",
               "Adam/SGD 100-step trajectories on mean((x@w+b-y)^2), float64",
               optim_cases())


if __name__ == "__main__":
    main()
