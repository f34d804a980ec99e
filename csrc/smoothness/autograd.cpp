// Autograd kernel of edgestereo_ops::edge_aware_smoothness, in C++ rather than with
// torch.library.register_autograd: the Python autograd layer costs ~45 us per
// forward + backward call, more than the whole loss takes at the pyramid's smallest
// scale (the issue asks for < ~30 us of overhead). The backward is the dispatcher
// op edge_aware_smoothness_backward, so torch.compile / AOTAutograd trace it (with
// its Python fake kernel) like any other op.
#include <ATen/core/dispatch/Dispatcher.h>
#include <torch/csrc/autograd/custom_function.h>
#include <torch/library.h>

#include <optional>
#include <string>
#include <tuple>

namespace edgestereo {
namespace smoothness {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

at::Tensor call_forward(const at::Tensor& d, const at::Tensor& e, double beta,
                        const std::optional<at::Tensor>& mask, c10::string_view reduction) {
  static const auto op =
      c10::Dispatcher::singleton()
          .findSchemaOrThrow("edgestereo_ops::edge_aware_smoothness", "")
          .typed<at::Tensor(const at::Tensor&, const at::Tensor&, double,
                            const std::optional<at::Tensor>&, c10::string_view)>();
  return op.call(d, e, beta, mask, reduction);
}

std::tuple<at::Tensor, at::Tensor> call_backward(const at::Tensor& g, const at::Tensor& d,
                                                 const at::Tensor& e, double beta,
                                                 const std::optional<at::Tensor>& mask,
                                                 c10::string_view reduction, bool need_d,
                                                 bool need_e) {
  static const auto op =
      c10::Dispatcher::singleton()
          .findSchemaOrThrow("edgestereo_ops::edge_aware_smoothness_backward", "")
          .typed<std::tuple<at::Tensor, at::Tensor>(
              const at::Tensor&, const at::Tensor&, const at::Tensor&, double,
              const std::optional<at::Tensor>&, c10::string_view, bool, bool)>();
  return op.call(g, d, e, beta, mask, reduction, need_d, need_e);
}

class Smoothness : public torch::autograd::Function<Smoothness> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& d, const at::Tensor& e,
                            double beta, const std::optional<at::Tensor>& mask,
                            c10::string_view reduction) {
    at::AutoDispatchBelowADInplaceOrView below;
    at::Tensor out = call_forward(d, e, beta, mask, reduction);
    // Each gradient needs both maps (and the mask); nothing else is kept.
    ctx->save_for_backward({d, e, mask.has_value() ? *mask : at::Tensor()});
    ctx->saved_data["beta"] = beta;
    ctx->saved_data["reduction"] = std::string(reduction);
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const variable_list saved = ctx->get_saved_variables();
    const bool need_d = ctx->needs_input_grad(0), need_e = ctx->needs_input_grad(1);
    std::optional<at::Tensor> mask;
    if (saved[2].defined()) mask = saved[2];
    const std::string reduction = ctx->saved_data["reduction"].toStringRef();
    auto [grad_d, grad_e] = call_backward(grads[0], saved[0], saved[1],
                                          ctx->saved_data["beta"].toDouble(), mask, reduction,
                                          need_d, need_e);
    // One entry per forward argument: disparity, edge, beta, mask, reduction.
    return {need_d ? grad_d : at::Tensor(), need_e ? grad_e : at::Tensor(), at::Tensor(),
            at::Tensor(), at::Tensor()};
  }
};

at::Tensor autograd_forward(const at::Tensor& d, const at::Tensor& e, double beta,
                            const std::optional<at::Tensor>& mask, c10::string_view reduction) {
  if (!at::GradMode::is_enabled() || !(d.requires_grad() || e.requires_grad())) {
    at::AutoDispatchBelowADInplaceOrView below;
    return call_forward(d, e, beta, mask, reduction);
  }
  return Smoothness::apply(d, e, beta, mask, reduction);
}

}  // namespace

TORCH_LIBRARY_IMPL(edgestereo_ops, Autograd, m) {
  m.impl("edge_aware_smoothness", &autograd_forward);
}

}  // namespace smoothness
}  // namespace edgestereo
