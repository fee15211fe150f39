// pnp_autograd_demo: a small end-to-end use of the autograd, run by scripts/demo.sh until the
// detector exists. A two-layer convolutional network learns to reproduce a fixed random
// "teacher" convolutional network on random images, with plain SGD; it prints the loss as it
// falls. Everything here is the real library: conv2d, relu, smooth-l1, the tape.
#include <chrono>
#include <cstdio>

#include "autograd/autograd.h"

using namespace pnp;
using V = Var<float>;

int main() {
  Rng rng(2026);
  // x [8, 4, 24, 24] -> teacher -> y [8, 2, 24, 24]
  const Tensor<float> x = Tensor<float>::normal({8, 4, 24, 24}, rng);
  const V teacher_w(Tensor<float>::normal({2, 4, 3, 3}, rng, 0.0, 0.3));
  Conv2dOptions same;
  same.set_padding(1);
  const Tensor<float> target = conv2d(V(x), teacher_w, V(), same).value();

  V w1 = V::parameter(Tensor<float>::normal({16, 4, 3, 3}, rng, 0.0, 0.2));  // [16, 4, 3, 3]
  V b1 = V::parameter(Tensor<float>::zeros({16}));
  V w2 = V::parameter(Tensor<float>::normal({2, 16, 3, 3}, rng, 0.0, 0.1));  // [2, 16, 3, 3]
  V b2 = V::parameter(Tensor<float>::zeros({2}));
  std::vector<V*> params = {&w1, &b1, &w2, &b2};
  const double lr = 0.05;
  const auto start = std::chrono::steady_clock::now();
  double first = 0, last = 0;
  for (int step = 0; step <= 300; ++step) {
    V h = relu(conv2d(V(x), w1, b1, same));  // [8, 16, 24, 24]
    V y = conv2d(h, w2, b2, same);           // [8, 2, 24, 24]
    V loss = smooth_l1(y, target, 0.1);
    loss.backward();
    {
      NoGradGuard no_grad;
      for (V* p : params) {
        p->mutable_value().array() -= float(lr) * p->grad().array();
        p->zero_grad();
      }
    }
    if (step == 0) first = loss.item();
    last = loss.item();
    if (step % 50 == 0) std::printf("step %3d  smooth-l1 loss %.5f\n", step, loss.item());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("loss %.5f -> %.5f in %.2f s (%.0f steps/s)\n", first, last, seconds, 301 / seconds);
  return last < first ? 0 : 1;
}
