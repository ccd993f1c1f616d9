#include "net/onednn_conv.h"

#include <algorithm>
#include <map>
#include <mutex>
#include <tuple>
#include <unordered_map>

#include <ATen/record_function.h>
#include <oneapi/dnnl/dnnl.hpp>

#include "io/error.h"
#include "net/channel_lanes.h"
#include "net/unet_summary.h"

namespace iic {

namespace {

using dnnl::memory;
using Tag = memory::format_tag;
using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

dnnl::engine& cpu_engine() {
  static dnnl::engine e(dnnl::engine::kind::cpu, 0);
  return e;
}

// Every primitive gets its scratchpad from the caller: one plan (and its
// primitives) per shape serves every thread, and oneDNN's own scratchpad
// is one per process unless it was built for concurrent execution, so
// side-by-side DIP runs sharing it raced.
dnnl::primitive_attr user_scratchpad() {
  dnnl::primitive_attr attr;
  attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
  return attr;
}

// A reorder between two layouts, or nothing where they are the same.
struct Reorder {
  memory::desc from, to, scratch;
  dnnl::reorder prim;
  bool needed = false;
  Reorder() = default;
  Reorder(const memory::desc& f, const memory::desc& t) : from(f), to(t), needed(f != t) {
    if (!needed) return;
    const dnnl::reorder::primitive_desc pd(cpu_engine(), f, cpu_engine(), t, user_scratchpad());
    prim = dnnl::reorder(pd), scratch = pd.scratchpad_desc();
  }
};

// Everything oneDNN needs for one shape, made once: the three primitives,
// each in the layouts it runs fastest in (oneDNN's "any"; its optimised
// backward-data kernel wants the weights blocked differently from the
// forward's, and forcing the forward's layout on it selects the reference
// implementation, 1000x slower), and the reorders between those layouts and
// PyTorch's plain NCHW and the caller's weight layout (OIHW or the stored one).
struct ConvPlan : torch::CustomClassHolder {
  dnnl::primitive fwd, bwd_data, bwd_weights;
  memory::desc fwd_scratch, data_scratch, wts_scratch;  // their scratchpads
  memory::desc bias;
  std::vector<int64_t> out_sizes;                      // [B, Cout, H', W'], or blocked [B, Cout/b, H', W', b]
  Reorder fwd_src, fwd_weights, fwd_dst;              // x -> src, w -> weights, dst -> y
  Reorder data_diff_dst, data_weights, data_diff_src;  // dy -> diff_dst, w -> weights, diff_src -> dx
  Reorder wts_src, wts_diff_dst, wts_diff_weights;     // x -> src, dy -> diff_dst, diff_weights -> dw
  bool optimised = true;  // false: some pass has only oneDNN's reference kernel here
  // The up-sampling's forward as a 1x1 convolution to 4 Cout channels (one
  // per kernel tap) on the input's grid, then each tap's channels put in
  // place: oneDNN's deconvolution forward runs at a fifth of its backward
  // passes' rate at these shapes.
  bool up_as_1x1 = false;
  dnnl::convolution_forward up_fwd;
  memory::desc up_scratch;
  Reorder up_src, up_weights, up_dst;  // x -> src; [4 Cout, Cin, 1, 1] plain -> weights; dst -> the caller's layout
  // Profiler names of its three passes (iic_bench dip --profile).
  const char *fwd_name = "", *data_name = "", *weights_name = "";
};

enum class Op { conv3x3, up2x2 };

// The op, B, Cin, Cout, H, W, whether the weights come in the stored
// layout (onednn_weights) rather than LibTorch's plain one, and the
// activations' channel block (0: plain NCHW; see to_blocked).
using Key = std::tuple<Op, int64_t, int64_t, int64_t, int64_t, int64_t, bool, int64_t>;

bool is_reference(const std::string& impl) { return impl.rfind("ref", 0) == 0; }

// The caller's activations: plain NCHW (block 0) or channel-blocked.
memory::desc activation_desc(const memory::dims& d, int64_t block) {
  const Tag tag = block == 16 ? Tag::nChw16c : block == 8 ? Tag::nChw8c : Tag::nchw;
  return memory::desc(d, memory::data_type::f32, tag);
}

memory::desc plain_weights_desc(int64_t cin, int64_t cout) {
  return memory::desc({cout, cin, 3, 3}, memory::data_type::f32, Tag::oihw);
}

// The layout the forward convolution picks for these channel counts (at a
// mid-sized image; oneDNN's direct kernels block the weights by channel
// only), or plain OIHW where that layout is padded (channels off its
// blocks) and so would not hold the same number of values.
memory::desc stored_weights_desc(int64_t cin, int64_t cout) {
  static std::mutex mu;
  static std::map<std::pair<int64_t, int64_t>, memory::desc> layouts;
  std::lock_guard<std::mutex> lock(mu);
  auto it = layouts.find({cin, cout});
  if (it == layouts.end()) {
    const auto f32 = memory::data_type::f32;
    const memory::dims src_d = {1, cin, 32, 32}, dst_d = {1, cout, 32, 32};
    dnnl::convolution_forward::primitive_desc fpd(
        dnnl::convolution_forward::desc(dnnl::prop_kind::forward_training, dnnl::algorithm::convolution_direct,
                                        memory::desc(src_d, f32, Tag::any), memory::desc({cout, cin, 3, 3}, f32, Tag::any),
                                        memory::desc({cout}, f32, Tag::x), memory::desc(dst_d, f32, Tag::any), {1, 1},
                                        {1, 1}, {1, 1}),
        cpu_engine());
    memory::desc d = fpd.weights_desc();
    if (d.get_size() != size_t(cout * cin * 9) * sizeof(float)) d = plain_weights_desc(cin, cout);
    it = layouts.emplace(std::make_pair(cin, cout), d).first;
  }
  return it->second;
}

// The three primitives of a convolution or a deconvolution (their
// interfaces are the same), each in the layouts it asks for, and the
// reorders from and to the caller's (activations in `block`, see activation_desc).
template <class Fwd, class Data, class Weights>
c10::intrusive_ptr<ConvPlan> plan_from(dnnl::algorithm alg, const memory::dims& src_d, const memory::dims& w_d,
                                       const memory::dims& dst_d, const memory::dims& stride, const memory::dims& pad,
                                       const memory::desc& user_w, int64_t block) {
  const auto f32 = memory::data_type::f32;
  const memory::desc any_src(src_d, f32, Tag::any), any_w(w_d, f32, Tag::any), any_dst(dst_d, f32, Tag::any);
  const memory::desc bias({dst_d[1]}, f32, Tag::x), plain_src = activation_desc(src_d, block),
                                                    plain_dst = activation_desc(dst_d, block);
  auto& eng = cpu_engine();
  const dnnl::primitive_attr attr = user_scratchpad();
  const typename Fwd::primitive_desc fpd(
      typename Fwd::desc(dnnl::prop_kind::forward_training, alg, any_src, any_w, bias, any_dst, stride, pad, pad), attr, eng);
  const typename Data::primitive_desc dpd(typename Data::desc(alg, any_src, any_w, any_dst, stride, pad, pad), attr, eng,
                                          fpd);
  const typename Weights::primitive_desc wpd(typename Weights::desc(alg, any_src, any_w, bias, any_dst, stride, pad, pad),
                                             attr, eng, fpd);
  auto plan = c10::make_intrusive<ConvPlan>();
  plan->bias = bias;
  plan->optimised = !is_reference(fpd.impl_info_str()) && !is_reference(dpd.impl_info_str()) &&
                    !is_reference(wpd.impl_info_str());
  plan->fwd = Fwd(fpd);
  plan->bwd_data = Data(dpd);
  plan->bwd_weights = Weights(wpd);
  plan->fwd_scratch = fpd.scratchpad_desc(), plan->data_scratch = dpd.scratchpad_desc();
  plan->wts_scratch = wpd.scratchpad_desc();
  plan->out_sizes.assign(dst_d.begin(), dst_d.end());
  if (block) plan->out_sizes = {dst_d[0], dst_d[1] / block, dst_d[2], dst_d[3], block};
  const bool up = alg == dnnl::algorithm::deconvolution_direct;
  plan->fwd_name = up ? "iic::up2x2 forward" : "iic::conv3x3 forward";
  plan->data_name = up ? "iic::up2x2 backward data" : "iic::conv3x3 backward data";
  plan->weights_name = up ? "iic::up2x2 backward weights" : "iic::conv3x3 backward weights";
  plan->fwd_src = Reorder(plain_src, fpd.src_desc());
  plan->fwd_weights = Reorder(user_w, fpd.weights_desc());
  plan->fwd_dst = Reorder(fpd.dst_desc(), plain_dst);
  plan->data_diff_dst = Reorder(plain_dst, dpd.diff_dst_desc());
  plan->data_weights = Reorder(user_w, dpd.weights_desc());
  plan->data_diff_src = Reorder(dpd.diff_src_desc(), plain_src);
  plan->wts_src = Reorder(plain_src, wpd.src_desc());
  plan->wts_diff_dst = Reorder(plain_dst, wpd.diff_dst_desc());
  plan->wts_diff_weights = Reorder(wpd.diff_weights_desc(), user_w);
  return plan;
}

// The up-sampling's forward as a 1x1 convolution (ConvPlan::up_as_1x1), in
// the layouts it asks for whatever the caller's, so that plain and blocked
// callers get the same arithmetic (and bits) on every CPU.
void add_up_as_1x1(ConvPlan& plan, int64_t B, int64_t cin, int64_t cout, int64_t H, int64_t W, int64_t block) {
  const auto f32 = memory::data_type::f32;
  const memory::dims src_d = {B, cin, H, W}, dst_d = {B, 4 * cout, H, W};
  const dnnl::convolution_forward::primitive_desc pd(
      dnnl::convolution_forward::desc(dnnl::prop_kind::forward_training, dnnl::algorithm::convolution_direct,
                                      memory::desc(src_d, f32, Tag::any), memory::desc({4 * cout, cin, 1, 1}, f32, Tag::any),
                                      memory::desc(dst_d, f32, Tag::any), {1, 1}, {0, 0}, {0, 0}),
      user_scratchpad(), cpu_engine());
  if (is_reference(pd.impl_info_str())) return;
  plan.up_fwd = dnnl::convolution_forward(pd);
  plan.up_scratch = pd.scratchpad_desc();
  plan.up_src = Reorder(activation_desc(src_d, block), pd.src_desc());
  plan.up_weights = Reorder(memory::desc({4 * cout, cin, 1, 1}, f32, Tag::oihw), pd.weights_desc());
  plan.up_dst = Reorder(pd.dst_desc(), activation_desc(dst_d, block));
  plan.up_as_1x1 = true;
}

c10::intrusive_ptr<ConvPlan> make_plan(const Key& k) {
  const auto [op, B, cin, cout, H, W, stored, block] = k;
  if (op == Op::up2x2) {
    // LibTorch's transposed-convolution weights are [Cin, Cout, 2, 2]:
    // oneDNN's (Cout, Cin, kh, kw) stored input-channel first.
    const memory::dims w_d = {cout, cin, 2, 2};
    auto plan = plan_from<dnnl::deconvolution_forward, dnnl::deconvolution_backward_data, dnnl::deconvolution_backward_weights>(
        dnnl::algorithm::deconvolution_direct, {B, cin, H, W}, w_d, {B, cout, 2 * H, 2 * W}, {2, 2}, {0, 0},
        memory::desc(w_d, memory::data_type::f32, Tag::iohw), block);
    add_up_as_1x1(*plan, B, cin, cout, H, W, block);
    return plan;
  }
  // The caller's weight layout: plain OIHW, or the stored one.
  return plan_from<dnnl::convolution_forward, dnnl::convolution_backward_data, dnnl::convolution_backward_weights>(
      dnnl::algorithm::convolution_direct, {B, cin, H, W}, {cout, cin, 3, 3}, {B, cout, H, W}, {1, 1}, {1, 1},
      stored ? stored_weights_desc(cin, cout) : plain_weights_desc(cin, cout), block);
}

// One plan per shape for the life of the process, made under a mutex (as
// FFTW plans are) so concurrent callers share it.
c10::intrusive_ptr<ConvPlan> plan_for(const Key& k) {
  static std::mutex mu;
  static std::map<Key, c10::intrusive_ptr<ConvPlan>> plans;
  std::lock_guard<std::mutex> lock(mu);
  auto it = plans.find(k);
  if (it == plans.end()) it = plans.emplace(k, make_plan(k)).first;
  return it->second;
}

memory wrap(const memory::desc& d, const torch::Tensor& t) {
  return memory(d, cpu_engine(), const_cast<void*>(static_cast<const void*>(t.data_ptr<float>())));
}

// A float32 buffer of the size a (possibly blocked) layout needs.
torch::Tensor buffer_for(const memory::desc& d) { return torch::empty({int64_t(d.get_size() / sizeof(float))}); }

// Runs `p` with `args` and a scratchpad of this call's own (user_scratchpad).
// `name`: what the profiler calls this primitive's run (no cost when off).
void execute(const char* name, const dnnl::primitive& p, const memory::desc& scratch, dnnl::stream& s,
             std::unordered_map<int, memory> args) {
  RECORD_FUNCTION(name, std::vector<c10::IValue>());
  torch::Tensor pad;
  if (scratch.get_size() > 0) {
    pad = torch::empty({int64_t((scratch.get_size() + sizeof(float) - 1) / sizeof(float))});
    args.emplace(DNNL_ARG_SCRATCHPAD, wrap(scratch, pad));
  }
  p.execute(s, args);
  s.wait();  // `pad` is freed on return
}

// `plain` in the layout r.to: itself where no reorder is needed.
torch::Tensor to_layout(const Reorder& r, const torch::Tensor& plain, dnnl::stream& s) {
  if (!r.needed) return plain;
  torch::Tensor out = buffer_for(r.to);
  execute("iic::reorder", r.prim, r.scratch, s, {{DNNL_ARG_FROM, wrap(r.from, plain)}, {DNNL_ARG_TO, wrap(r.to, out)}});
  return out;
}

// `blocked` (layout r.from) into the plain tensor `out`, or `blocked` itself reshaped.
torch::Tensor from_layout(const Reorder& r, const torch::Tensor& blocked, torch::IntArrayRef sizes, dnnl::stream& s) {
  if (!r.needed) return blocked.view(sizes);
  torch::Tensor out = torch::empty(sizes);
  execute("iic::reorder", r.prim, r.scratch, s, {{DNNL_ARG_FROM, wrap(r.from, blocked)}, {DNNL_ARG_TO, wrap(r.to, out)}});
  return out;
}

// A plain tensor in a primitive's layout, reusing `done` (the same plain
// tensor already in layout `done_layout`; undefined: none) where the layouts agree.
torch::Tensor in_layout(const Reorder& r, const torch::Tensor& plain, const torch::Tensor& done,
                        const memory::desc& done_layout, dnnl::stream& s) {
  return done.defined() && r.to == done_layout ? done : to_layout(r, plain, s);
}

// tmp [B, 4 Cout / b, H, W, b] (tap k = 2 dy + dx first; b = 1: plain
// NCHW) -> y [B, Cout / b, 2H, 2W, b], each value plus its channel's bias:
// the sum over the input channels, then the bias, as oneDNN's
// deconvolution adds it.
template <int64_t b>
void place_taps(const float* tmp, const float* bias, float* y, int64_t B, int64_t cb, int64_t H, int64_t W) {
  at::parallel_for(0, B * cb * H, 1, [&](int64_t lo, int64_t hi) {
    for (int64_t row = lo; row < hi; ++row) {
      const int64_t i = row % H, c = (row / H) % cb, n = row / (H * cb);
      const float* bb = bias + c * b;
      for (int64_t k = 0; k < 4; ++k) {
        const float* src = tmp + (((n * 4 + k) * cb + c) * H + i) * W * b;
        float* dst = y + (((n * cb + c) * 2 * H + 2 * i + k / 2) * 2 * W + k % 2) * b;
        for (int64_t j = 0; j < W; ++j, src += b, dst += 2 * b)
          for (int64_t l = 0; l < b; ++l) dst[l] = src[l] + bb[l];
      }
    }
  });
}

// [Cin, Cout, 2, 2] -> [4 Cout, Cin, 1, 1], row k Cout + o holding tap k of
// output channel o: the values of permute({2, 3, 1, 0}), copied 16 input
// channels at a time so that the 16 rows read stay in the cache (LibTorch's
// strided copy of the largest, 131 K values, took 0.2 ms a step).
torch::Tensor taps_first(const torch::Tensor& w) {
  const int64_t cin = w.size(0), cout = w.size(1);
  torch::Tensor out = torch::empty({4 * cout, cin, 1, 1});
  const float* src = w.data_ptr<float>();
  float* dst = out.data_ptr<float>();
  constexpr int64_t tile = 16;
  for (int64_t i0 = 0; i0 < cin; i0 += tile) {
    const int64_t i1 = std::min(cin, i0 + tile);
    for (int64_t o = 0; o < cout; ++o)
      for (int64_t k = 0; k < 4; ++k) {
        float* row = dst + (k * cout + o) * cin;
        for (int64_t i = i0; i < i1; ++i) row[i] = src[(i * cout + o) * 4 + k];
      }
  }
  return out;
}

torch::Tensor up_forward_as_1x1(const ConvPlan& plan, const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b,
                                dnnl::stream& s) {
  // Output channel k Cout + o of the 1x1 convolution is tap k of channel o.
  const torch::Tensor w1 = taps_first(w);
  const torch::Tensor src = to_layout(plan.up_src, x, s), wts = to_layout(plan.up_weights, w1, s);
  torch::Tensor dst = buffer_for(plan.up_dst.from);
  execute(plan.fwd_name, plan.up_fwd, plan.up_scratch, s,
          {{DNNL_ARG_SRC, wrap(plan.up_src.to, src)}, {DNNL_ARG_WEIGHTS, wrap(plan.up_weights.to, wts)},
           {DNNL_ARG_DST, wrap(plan.up_dst.from, dst)}});
  const torch::Tensor tmp = to_layout(plan.up_dst, dst, s);
  const auto& o = plan.out_sizes;  // [B, Cout, 2H, 2W] or blocked [B, Cout / b, 2H, 2W, b]
  torch::Tensor y = torch::empty(o);
  const int64_t blk = o.size() == 5 ? o[4] : 1, B = o[0], cb = o[1], H = o[2] / 2, W = o[3] / 2;
  const float *t = tmp.data_ptr<float>(), *bias = b.data_ptr<float>();
  float* out = y.data_ptr<float>();
  if (blk == 16) place_taps<16>(t, bias, out, B, cb, H, W);
  else if (blk == 8) place_taps<8>(t, bias, out, B, cb, H, W);
  else place_taps<1>(t, bias, out, B, cb, H, W);
  return y;
}

struct OneDnnConvFunction : public torch::autograd::Function<OneDnnConvFunction> {
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x_in, const torch::Tensor& w_in,
                               const torch::Tensor& b_in, const c10::intrusive_ptr<ConvPlan>& plan) {
    const torch::Tensor x = x_in.contiguous(), w = w_in.contiguous();
    const torch::Tensor b = b_in.contiguous();
    dnnl::stream s(cpu_engine());
    if (plan->up_as_1x1) {
      torch::Tensor y = up_forward_as_1x1(*plan, x, w, b, s);
      ctx->save_for_backward({x, w, torch::Tensor(), torch::Tensor()});  // no forward layouts to share
      ctx->saved_data["plan"] = c10::IValue::make_capsule(plan);
      return y;
    }
    const torch::Tensor src = to_layout(plan->fwd_src, x, s);
    const torch::Tensor wts = to_layout(plan->fwd_weights, w, s);
    torch::Tensor dst = buffer_for(plan->fwd_dst.from);
    execute(plan->fwd_name, plan->fwd, plan->fwd_scratch, s, {{DNNL_ARG_SRC, wrap(plan->fwd_src.to, src)},
                                              {DNNL_ARG_WEIGHTS, wrap(plan->fwd_weights.to, wts)},
                                              {DNNL_ARG_BIAS, wrap(plan->bias, b)},
                                              {DNNL_ARG_DST, wrap(plan->fwd_dst.from, dst)}});
    torch::Tensor y = from_layout(plan->fwd_dst, dst, plan->out_sizes, s);
    s.wait();
    // The plain and the forward's blocked input and weights: the backward
    // passes take whichever their layouts match.
    ctx->save_for_backward({x, w, src, wts});
    ctx->saved_data["plan"] = c10::IValue::make_capsule(plan);
    return y;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor &x = saved[0], &w = saved[1], &src = saved[2], &wts = saved[3];
    const auto plan = c10::static_intrusive_pointer_cast<ConvPlan>(ctx->saved_data["plan"].toCapsule());
    const torch::Tensor dy = grads[0].contiguous();
    dnnl::stream s(cpu_engine());
    torch::Tensor dx, dw, db;
    torch::Tensor diff_dst = to_layout(plan->data_diff_dst, dy, s);
    if (ctx->needs_input_grad(0)) {
      const torch::Tensor data_w = in_layout(plan->data_weights, w, wts, plan->fwd_weights.to, s);
      torch::Tensor diff_src = buffer_for(plan->data_diff_src.from);
      execute(plan->data_name, plan->bwd_data, plan->data_scratch, s,
              {{DNNL_ARG_DIFF_DST, wrap(plan->data_diff_dst.to, diff_dst)},
               {DNNL_ARG_WEIGHTS, wrap(plan->data_weights.to, data_w)},
               {DNNL_ARG_DIFF_SRC, wrap(plan->data_diff_src.from, diff_src)}});
      dx = from_layout(plan->data_diff_src, diff_src, x.sizes(), s);
    }
    if (ctx->needs_input_grad(1) || ctx->needs_input_grad(2)) {
      const torch::Tensor wsrc = in_layout(plan->wts_src, x, src, plan->fwd_src.to, s);
      const torch::Tensor wdd = in_layout(plan->wts_diff_dst, dy, diff_dst, plan->data_diff_dst.to, s);
      torch::Tensor diff_w = buffer_for(plan->wts_diff_weights.from), diff_b = torch::empty({int64_t(plan->bias.get_size() / sizeof(float))});
      execute(plan->weights_name, plan->bwd_weights, plan->wts_scratch, s,
              {{DNNL_ARG_SRC, wrap(plan->wts_src.to, wsrc)},
               {DNNL_ARG_DIFF_DST, wrap(plan->wts_diff_dst.to, wdd)},
               {DNNL_ARG_DIFF_WEIGHTS, wrap(plan->wts_diff_weights.from, diff_w)},
               {DNNL_ARG_DIFF_BIAS, wrap(plan->bias, diff_b)}});
      dw = from_layout(plan->wts_diff_weights, diff_w, w.sizes(), s);
      if (ctx->needs_input_grad(2)) db = diff_b;
    }
    s.wait();
    return {dx, dw, db, torch::Tensor()};
  }
};

}  // namespace

std::string onednn_version() {
  const dnnl_version_t* v = dnnl_version();
  return std::to_string(v->major) + "." + std::to_string(v->minor) + "." + std::to_string(v->patch);
}

torch::Tensor onednn_weights(const torch::Tensor& oihw) {
  if (oihw.dim() != 4 || oihw.size(2) != 3 || oihw.size(3) != 3 || oihw.scalar_type() != torch::kFloat32)
    throw InputError("onednn_weights: expected float32 weights [Cout, Cin, 3, 3]");
  const int64_t cout = oihw.size(0), cin = oihw.size(1);
  const memory::desc to = stored_weights_desc(cin, cout);
  if (to == plain_weights_desc(cin, cout)) return oihw;
  dnnl::stream s(cpu_engine());
  const torch::Tensor out = to_layout(Reorder(plain_weights_desc(cin, cout), to), oihw.contiguous(), s);
  s.wait();
  return out;
}

torch::Tensor plain_weights(const torch::Tensor& w, int64_t cout, int64_t cin) {
  if (w.dim() == 4) return w;
  if (w.dim() != 1 || w.numel() != cout * cin * 9) throw InputError("plain_weights: not the stored weights of this shape");
  dnnl::stream s(cpu_engine());
  const torch::Tensor out =
      from_layout(Reorder(stored_weights_desc(cin, cout), plain_weights_desc(cin, cout)), w.contiguous(), {cout, cin, 3, 3}, s);
  s.wait();
  return out;
}

int activation_block() {
  static const int block = [] {
    // A mid-sized convolution of the U-Net (64 -> 64 channels at 32 x 32)
    // with the layouts left to oneDNN: its choice for this CPU.
    const auto f32 = memory::data_type::f32;
    const memory::dims act = {1, 64, 32, 32};
    const dnnl::convolution_forward::primitive_desc fpd(
        dnnl::convolution_forward::desc(dnnl::prop_kind::forward_training, dnnl::algorithm::convolution_direct,
                                        memory::desc(act, f32, Tag::any), memory::desc({64, 64, 3, 3}, f32, Tag::any),
                                        memory::desc({64}, f32, Tag::x), memory::desc(act, f32, Tag::any), {1, 1}, {1, 1},
                                        {1, 1}),
        cpu_engine());
    if (is_reference(fpd.impl_info_str())) return 0;
    for (int b : {16, 8})
      if (fpd.src_desc() == activation_desc(act, b) && fpd.dst_desc() == activation_desc(act, b)) return b;
    return 0;
  }();
  return block;
}

torch::Tensor to_blocked(const torch::Tensor& x, int64_t block) {
  if (x.dim() != 4 || (block != 8 && block != 16) || x.size(1) % block)
    throw InputError("to_blocked: expected x [B, C, H, W] with C a multiple of the block (8 or 16)");
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  if ((x.requires_grad() && torch::GradMode::is_enabled()) || x.scalar_type() != torch::kFloat32)
    return x.reshape({B, C / block, block, H, W}).permute({0, 1, 3, 4, 2}).contiguous();
  // Outside autograd (the network's input, every step): the same copy,
  // a tile of positions at a time (LibTorch's strided copy of it took
  // 0.1 ms a step at 64 x 64, 0.4-0.8 ms at 128 x 128).
  const torch::Tensor xc = x.contiguous();
  torch::Tensor out = torch::empty({B, C / block, H, W, block});
  const float* src = xc.data_ptr<float>();
  float* dst = out.data_ptr<float>();
  const int64_t hw = H * W;
  with_lanes(block, [&](auto lanes) {
    constexpr int64_t b = decltype(lanes)::value;
    for (int64_t g = 0; g < B * (C / b); ++g) {
      const float* in = src + g * b * hw;  // channel block g's b planes
      float* o = dst + g * b * hw;
      constexpr int64_t tile = 64;
      for (int64_t s0 = 0; s0 < hw; s0 += tile) {
        const int64_t s1 = std::min(hw, s0 + tile);
        for (int64_t l = 0; l < b; ++l)
          for (int64_t p = s0; p < s1; ++p) o[p * b + l] = in[l * hw + p];
      }
    }
  });
  return out;
}

torch::Tensor to_plain(const torch::Tensor& x) {
  if (x.dim() != 5) throw InputError("to_plain: expected a blocked x [B, C/b, H, W, b]");
  return x.permute({0, 1, 4, 2, 3}).reshape({x.size(0), x.size(1) * x.size(4), x.size(2), x.size(3)});
}

namespace {

// The activations' channel block of x (0: plain [B, C, H, W]), checked.
int64_t block_of(const torch::Tensor& x, const char* what) {
  const int64_t lanes = lanes_of(x);
  if (lanes) return lanes == 1 ? 0 : lanes;
  throw InputError(std::string(what) + ": expected x [B, Cin, H, W] or blocked [B, Cin/b, H, W, b] with b 8 or 16");
}

void check_float_cpu(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias, const char* what) {
  if (x.scalar_type() != torch::kFloat32 || weight.scalar_type() != torch::kFloat32 || bias.scalar_type() != torch::kFloat32 ||
      !x.device().is_cpu())
    throw InputError(std::string(what) + ": float32 CPU tensors only");
}

}  // namespace

torch::Tensor onednn_conv3x3(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  const int64_t block = block_of(x, "onednn_conv3x3");
  if (!bias.defined() || bias.dim() != 1) throw InputError("onednn_conv3x3: expected x [B, Cin, H, W] and a bias [Cout]");
  const int64_t cin = block ? x.size(1) * block : x.size(1), cout = bias.size(0);
  const bool stored = weight.dim() == 1;
  if (stored ? weight.numel() != cout * cin * 9
             : (weight.dim() != 4 || weight.size(0) != cout || weight.size(1) != cin || weight.size(2) != 3 || weight.size(3) != 3))
    throw InputError("onednn_conv3x3: expected weight [Cout, Cin, 3, 3] or onednn_weights() of it");
  if (block && cout % block) throw InputError("onednn_conv3x3: blocked x needs Cout a multiple of the block");
  check_float_cpu(x, weight, bias, "onednn_conv3x3");
  auto plan = plan_for(Key{Op::conv3x3, x.size(0), cin, cout, x.size(2), x.size(3), stored, block});
  // Where oneDNN has only its reference kernels (an unusual CPU), LibTorch's own path is faster.
  if (!plan->optimised) {
    const torch::Tensor y = torch::conv2d(block ? to_plain(x) : x, stored ? plain_weights(weight, cout, cin) : weight, bias, 1, 1);
    return block ? to_blocked(y, block) : y;
  }
  return OneDnnConvFunction::apply(x, weight, bias, plan);
}

torch::Tensor onednn_up2x2(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  const int64_t block = block_of(x, "onednn_up2x2");
  const int64_t cin = block ? x.size(1) * block : x.size(1);
  if (weight.dim() != 4 || weight.size(0) != cin || weight.size(2) != 2 || weight.size(3) != 2 || !bias.defined() ||
      bias.dim() != 1 || bias.size(0) != weight.size(1))
    throw InputError("onednn_up2x2: expected x [B, Cin, H, W], weight [Cin, Cout, 2, 2] and bias [Cout]");
  const int64_t cout = weight.size(1);
  if (block && cout % block) throw InputError("onednn_up2x2: blocked x needs Cout a multiple of the block");
  check_float_cpu(x, weight, bias, "onednn_up2x2");
  auto plan = plan_for(Key{Op::up2x2, x.size(0), cin, cout, x.size(2), x.size(3), false, block});
  if (!plan->optimised) {
    const torch::Tensor y = torch::conv_transpose2d(block ? to_plain(x) : x, weight, bias, 2);
    return block ? to_blocked(y, block) : y;
  }
  return OneDnnConvFunction::apply(x, weight, bias, plan);
}

}  // namespace iic
