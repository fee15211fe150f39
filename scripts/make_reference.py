#!/usr/bin/python3
"""Generate PyTorch reference values for the PnPNet-C++ op tests.

The C++ tests compare our forward and backward passes against these values in
double precision (1e-10 relative), so every tensor here is float64 and the
random draws are seeded: running the script twice gives identical files.

Run from the repository root with Debian's Python (it has torch installed):

    /usr/bin/python3 scripts/make_reference.py

It writes tests/data/reference_{conv2d,pool,sample,loss}.json. Those files are
committed, so building and running the C++ tests never needs Python or torch.

Gradient convention for every case: a standard-normal cotangent `grad_out` of
the output's shape is drawn, `(out * grad_out).sum().backward()` is run and
`grad_<input>` is stored for each differentiable input.
"""

import json
import os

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

def main():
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


if __name__ == "__main__":
    main()
