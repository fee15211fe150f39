#!/usr/bin/env python3
"""The step-time model of docs/scaling.md: K nodes, one clip a node (B = K), a ring-allreduce-sized
exchange over 10 and 100 Gb/s; prints the prediction table (markdown).

    python3 scripts/scaling_model.py

t_clip is measured on this machine (docs/scaling.md's table of sources); S is the float32
gradient (`pnp_train` prints the parameter count); the wait for the slowest clip is left out."""

PHASES = [  # name, t_clip (s), S (bytes), buckets of 2^20 floats
    ("synthetic detector phase", 0.172, 5.40e6, 2),
    ("synthetic PnPNet clips", 1.58, 5.40e6, 2),
    ("nuScenes detector", 1.11, 18.1e6, 5),
    ("nuScenes PnPNet clips (estimate)", 10.0, 18.9e6, 5),
]
NETWORKS = [("10 Gb/s", 1.25e9, 30e-6), ("100 Gb/s", 12.5e9, 5e-6)]  # name, bytes/s, latency (s)
T_ADAM = 0.005  # the optimizer step, the same at every K


def main():
    print("| phase | network | K = 8, B = 8: step | exchange | speed-up | K = 64, B = 64: step | exchange | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    for name, t_clip, size, buckets in PHASES:
        for network, bandwidth, latency in NETWORKS:
            row = [name, network]
            for k in (8, 64):
                exchange = 2 * (k - 1) / k * size / bandwidth + 2 * (k - 1) * buckets * latency
                step = t_clip + exchange + T_ADAM  # B / K = 1 clip a node
                one_node = k * t_clip + T_ADAM
                row += ["%.3f s" % step, "%.1f ms (%.1f%%)" % (exchange * 1e3, 100 * exchange / step), "%.1fx" % (one_node / step)]
            print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
