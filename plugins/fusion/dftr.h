// fusion/dftr: the Deep Fusion Transformer block [DFTr] with its residual wrapper, as the released
// code builds it at the stages ds3 and up0 (docs/references.md §1.3–1.4).
//
// Wrapper (DftrWrapper), per stage, features F_I ∈ B×C_r×H×W and F_P ∈ B×C_p×N:
//   r = ConvBnRelu(C_r→D)(F_I) flattened to B×D×(H·W);  p = ConvBnRelu(C_p→D)(F_P) as B×D×N;
//   (r', p') = DftrBlock(r, p);
//   F_I ← F_I + ConvBnRelu(D→C_r)(r');  F_P ← F_P + ConvBnRelu(D→C_p)(p').
// Block (DftrBlock), F_r ∈ B×D×N_r, F_p ∈ B×D×N_p:
//   1. point→RGB cross-attention (GlobalCrossAttention): g_r = max over tokens of F_r, one query
//      g_r W_q against keys/values F_p W_k, F_p W_v (no bias), h heads, scale (D/h)^-1/2; z_r = W_o
//      concat_h(softmax(q kᵀ s) v) + b_o.
//        variant `paper`:    F_r' = F_r + z_r (z_r added to every token, F_I + R(F_out) in the paper);
//        variant `released`: F_r' = g_r + z_r for every token (DFTr.py's CrossAttention_csvit).
//   2. RGB→point cross-attention, the same with roles swapped and keys/values from F_r'.
//   3. X = Dropout([F_r' | F_p']ᵀ + E), E ∈ 1×(N_r+N_p)×D learnable, zero-initialised.
//   4. `layers` pre-LN transformer layers: X += MHSA(LN X); X += MLP(LN X), MLP D→ratio·D, GELU,
//      →D, dropout; MHSA with biased q/k/v/out projections, scale (D/h)^-1/2.
//   5. Final LayerNorm, split back into B×D×N_r and B×D×N_p.
// Dropout (rate `dropout`) is applied where DFTr.py applies it: attention probabilities and
// projection outputs of both attention kinds, the embedding sum, the MLP output.
//
// Memory: self-attention is computed in query chunks of `attention_chunk` rows (ChunkedAttention),
// so the score matrix held at once is B×h×chunk×T instead of B×h×T×T (T = 19 400 at up0: 3.0 GB
// for the full matrix, 0.16 GB for 1024-row chunks). Each chunk row gets its full softmax, so the
// result equals unchunked attention up to float rounding. With autograd on, every chunk's
// probabilities are kept for the backward pass (O(T²) again): chunking bounds inference memory.
// Without autograd, dropout or autocast one chunk×T buffer for one head serves every chunk and
// head (softmax in place, products written into the output rows): the same values, no fresh
// scores per chunk (plugins/fusion/README.md).
//
// Module names follow DFTr.py inside the block (pre_p2r_attn.{wq,wk,wv,proj}, pos_emb,
// trans_blocks.<i>.{ln_input,ln_output,sa.{que_proj,key_proj,val_proj,out_proj},mlp.{0,2}}, ln_f);
// the wrapper's are rgb_pre, point_pre, dftr, rgb_post, point_post (plugins/fusion/README.md maps
// them to the reference's ds_fuse_*/up_fuse_* names).
//
// Thread-safety: see posevote/nn/interfaces.h (eval-mode Forward may run from several threads).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "posevote/config/schema.h"
#include "posevote/nn/interfaces.h"
#include "posevote/nn/sync_batch_norm.h"
#include "posevote/util/status.h"

namespace posevote::fusion {

// softmax(q kᵀ · scale) v over the last two dims, computed `chunk_rows` query rows at a time
// (chunk_rows <= 0 or >= the query count: all rows at once). q: ...×M×d, k and v: ...×T×d, same
// leading dims; returns ...×M×d. `dropout` is applied to the probabilities when `training`.
at::Tensor ChunkedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, double scale,
                            std::int64_t chunk_rows, double dropout, bool training);

// "2×64×19200", or "undefined": tensor sizes for error messages of the fusion plugins.
std::string ShapeText(const at::Tensor& t);

// "fusion/dftr at stage 'ds3'": who an error of a bound fusion module is about.
std::string StageLabel(std::string_view key, const nn::StageShape& shape);

enum class DftrVariant { kPaper, kReleased };

// Hyper-parameters of one DftrBlock (the plugin's Options minus the wrapper).
struct DftrBlockConfig {
  std::int64_t dim = 512;
  std::int64_t heads = 2;
  std::int64_t layers = 1;
  std::int64_t mlp_ratio = 2;
  double dropout = 0.1;
  DftrVariant variant = DftrVariant::kPaper;
  std::int64_t attention_chunk = 1024;
  std::int64_t image_tokens = 0;  // N_r: the positional embedding covers N_r + N_p tokens
  std::int64_t point_tokens = 0;  // N_p
};

// 1×1 Conv2d without bias + BatchNorm2d + ReLU (pt_utils.Conv2d(bn=True) of the reference);
// conv weights Kaiming-normal, BN weight 1, bias 0. Input B×C×H×W (points as B×C×N×1).
class ConvBnReluImpl : public torch::nn::Module {
 public:
  ConvBnReluImpl(std::int64_t in_channels, std::int64_t out_channels);
  at::Tensor forward(const at::Tensor& x);

 private:
  torch::nn::Conv2d conv_{nullptr};
  nn::SyncBatchNorm2d bn_{nullptr};
};
TORCH_MODULE(ConvBnRelu);

// The global-query cross-attention of step 1/2 (CrossAttention_csvit).
class GlobalCrossAttentionImpl : public torch::nn::Module {
 public:
  GlobalCrossAttentionImpl(std::int64_t dim, std::int64_t heads, double dropout);
  struct Output {
    at::Tensor global;  // B×D: max over the query tokens
    at::Tensor update;  // B×D: z = proj(attention(global query, keys/values)), after dropout
  };
  // query_tokens: B×D×N_q (only its max is used), kv_tokens: B×D×N_kv.
  Output forward(const at::Tensor& query_tokens, const at::Tensor& kv_tokens);

 private:
  std::int64_t heads_;
  double dropout_;
  torch::nn::Linear wq_{nullptr}, wk_{nullptr}, wv_{nullptr}, proj_{nullptr};
};
TORCH_MODULE(GlobalCrossAttention);

// Multi-head self-attention with chunked scores (DFTr.py's SelfAttention). x: B×T×D.
class ChunkedSelfAttentionImpl : public torch::nn::Module {
 public:
  ChunkedSelfAttentionImpl(std::int64_t dim, std::int64_t heads, double dropout, std::int64_t chunk_rows);
  at::Tensor forward(const at::Tensor& x);
  void set_chunk_rows(std::int64_t rows) { chunk_rows_ = rows; }

 private:
  std::int64_t heads_;
  double dropout_;
  std::int64_t chunk_rows_;
  torch::nn::Linear que_proj_{nullptr}, key_proj_{nullptr}, val_proj_{nullptr}, out_proj_{nullptr};
};
TORCH_MODULE(ChunkedSelfAttention);

// One pre-LN transformer layer (DFTr.py's TransformerBlock). x: B×T×D.
class TransformerLayerImpl : public torch::nn::Module {
 public:
  TransformerLayerImpl(std::int64_t dim, std::int64_t heads, std::int64_t mlp_ratio, double dropout,
                       std::int64_t chunk_rows);
  at::Tensor forward(const at::Tensor& x);
  ChunkedSelfAttention& attention() { return sa_; }

 private:
  torch::nn::LayerNorm ln_input_{nullptr}, ln_output_{nullptr};
  ChunkedSelfAttention sa_{nullptr};
  torch::nn::Sequential mlp_{nullptr};
};
TORCH_MODULE(TransformerLayer);

// The block of steps 1–5. Linear weights N(0, 0.02²), biases 0, LayerNorm 1/0, E = 0 (DFTr.py's
// _init_weights).
class DftrBlockImpl : public torch::nn::Module {
 public:
  explicit DftrBlockImpl(const DftrBlockConfig& config);
  // Steps 1–2 only (a test hook for the variants): returns (F_r', F_p'), B×D×N_r and B×D×N_p.
  std::pair<at::Tensor, at::Tensor> CrossAttend(const at::Tensor& rgb, const at::Tensor& points);
  // Steps 1–5. rgb: B×D×N_r, points: B×D×N_p with N_r, N_p as configured (TORCH_CHECK otherwise).
  std::pair<at::Tensor, at::Tensor> forward(const at::Tensor& rgb, const at::Tensor& points);
  // Query rows per self-attention chunk in every layer (<= 0: unchunked).
  void set_attention_chunk(std::int64_t rows);
  const DftrBlockConfig& config() const { return config_; }

 private:
  DftrBlockConfig config_;
  GlobalCrossAttention pre_p2r_attn_{nullptr}, pre_r2p_attn_{nullptr};
  at::Tensor pos_emb_;
  torch::nn::ModuleList trans_blocks_{nullptr};
  torch::nn::LayerNorm ln_f_{nullptr};
};
TORCH_MODULE(DftrBlock);

// The wrapper of docs/references.md §1.3 around one DftrBlock.
class DftrWrapperImpl : public torch::nn::Module {
 public:
  DftrWrapperImpl(std::int64_t image_channels, std::int64_t point_channels, const DftrBlockConfig& config);
  // image: B×C_r×H×W with H·W = N_r; points: B×C_p×N_p. Returns the updated features, same shapes.
  std::pair<at::Tensor, at::Tensor> forward(const at::Tensor& image, const at::Tensor& points);
  DftrBlock& block() { return dftr_; }

 private:
  ConvBnRelu rgb_pre_{nullptr}, point_pre_{nullptr};
  DftrBlock dftr_{nullptr};
  ConvBnRelu rgb_post_{nullptr}, point_post_{nullptr};
};
TORCH_MODULE(DftrWrapper);

struct DftrOptions {
  int dim = 512;                  // D, the token width (ds3: 2048, up0: 512 in [DFTr])
  int heads = 2;                  // attention heads of both attention kinds; must divide dim
  int layers = 1;                 // transformer layers
  int mlp_ratio = 2;              // MLP hidden width = mlp_ratio · dim (block_exp)
  double dropout = 0.1;           // every dropout of the block
  DftrVariant variant = DftrVariant::kPaper;  // paper | released
  int attention_chunk = 1024;     // query rows per self-attention chunk; 0 = unchunked
};

config::OptionsSchema<DftrOptions> DftrSchema();

// The plugin. Bind builds the modules for the stage's shapes (token counts N_r = H·W and
// N_p = num_points fix the positional embedding) and returns the same shape. Fuse returns
// kInvalidArgument naming the stage when the features do not have the bound shapes.
class DftrFusion final : public nn::FusionBlock {
 public:
  // kInvalidArgument with DftrSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<DftrFusion>> Create(const DftrOptions& options);
  std::shared_ptr<torch::nn::Module> module() const override;
  const DftrOptions& options() const { return options_; }
  // The bound wrapper (null before Bind).
  DftrWrapper wrapper() const { return wrapper_; }

 private:
  util::Result<nn::StageShape> BindImpl(const nn::StageShape& input) override;
  util::Result<std::pair<at::Tensor, at::Tensor>> FuseImpl(const at::Tensor& image_features,
                                                           const at::Tensor& point_features,
                                                           const nn::NetworkInput& input) override;
  explicit DftrFusion(const DftrOptions& options);
  DftrOptions options_;
  nn::StageShape bound_;
  DftrWrapper wrapper_{nullptr};
};

}  // namespace posevote::fusion
