//! Tensor parallelism for inference (issue 22): burn's `TransformerDecoder` forward with each
//! layer's attention split over threads by heads and its linear layers by output columns.
//!
//! A policy acting in one environment samples with a batch of one. The decoder's products
//! are then 8 tokens × 256 × 1024 at most, below burn-flex's threshold for a parallel product
//! (M·N·K ≥ 192³), and one row cannot be sharded, so one core does all the work (`perf stat`:
//! 0.999 CPUs used, docs/bench/README.md). Here each part computes its heads' attention, or its
//! columns of a linear layer (plus the activation after it), on its own thread, and the parts
//! are joined in order. Every output element is computed by the same product over the same
//! inputs as in [`TransformerDecoder::forward`], so the result is that forward's, bit for bit
//! (tested on flex in `core/tests/diffusion.rs`); the part count changes only the wall time.
//!
//! Each part's weights are copied into contiguous tensors once ([`SplitDecoder::new`],
//! [`SplitLinear::new`]; a sampler builds them once per call, for all its DDIM steps): a
//! product against a column view of the full weight runs 1.6–3× slower on flex than against
//! the same columns stored on their own, which made a first version of this split slower
//! than no split. Measured with
//! weights cold in cache, as they are in a forward (8 tokens, the 2-core bench host): 256 →
//! 1024 365 µs whole, 174 µs in two contiguous halves on two threads; 1024 → 256 269 → 221 µs;
//! 256 → 256 72 → 31 µs.
//!
//! Inference only: dropout is skipped (our decoders have none, and burn applies none outside
//! autodiff), padding masks are not supported (the ε-transformer uses none), and the parts'
//! ops are not meant for autodiff. Imports burn and [`super::shard`].

use std::ops::Range;

use burn::nn::attention::MultiHeadAttention;
use burn::nn::transformer::{PositionWiseFeedForward, TransformerDecoder, TransformerDecoderLayer};
use burn::nn::{LayerNorm, Linear};
use burn::tensor::activation::{quiet_softmax, softmax};
use burn::tensor::module::linear;
use burn::tensor::{Bool, Device, Tensor, TensorData};

use super::shard::{on_threads, shard_ranges};

/// The attention masks of a decoder call, `true` where attention is blocked.
///
/// Shapes: `target` `[B, T, T]`, `memory` `[B, T, S]`.
#[derive(Clone, Copy)]
pub struct DecoderMasks<'a> {
    /// Self-attention mask over the target tokens.
    pub target: Option<&'a Tensor<3, Bool>>,
    /// Cross-attention mask from target to memory tokens.
    pub memory: Option<&'a Tensor<3, Bool>>,
}

/// A decoder's weights cut into `parts` contiguous parts per linear layer, for forwards
/// split over threads. Holds copies of the weights: build it after training, once per batch
/// of forwards (it does not follow later changes of the decoder).
pub struct SplitDecoder<'a> {
    layers: Vec<SplitLayer<'a>>,
}

/// One layer's parts; norms and the activation are the decoder's own.
struct SplitLayer<'a> {
    layer: &'a TransformerDecoderLayer,
    self_attn: SplitAttention,
    cross_attn: SplitAttention,
    /// Inner (d → d_ff) and outer (d_ff → d) linear layers of the feed-forward block.
    ff_inner: SplitLinear,
    ff_outer: SplitLinear,
}

/// An attention block's parts: per head group, its query and its key and value columns
/// (keys and values in one product, `[d, 2 · n · dk]`), and the output projection's columns.
struct SplitAttention {
    query: Vec<Part>,
    key_value: Vec<Part>,
    output: SplitLinear,
    /// Heads of each group.
    heads: Vec<usize>,
    dk: usize,
    min_float: f64,
    quiet_softmax: bool,
}

/// Columns of one or more linear layers side by side, stored contiguously.
struct Part {
    /// `[d_in, cols]`
    weight: Tensor<2>,
    /// `[cols]`
    bias: Option<Tensor<1>>,
}

/// A linear layer's weight and bias copied to the host (row-major `[d_in, d_out]`), to cut
/// parts from: a row-by-row copy there is several times faster than burn-flex's copy of a
/// strided column view (`copy_2d_tiled`, 11 % of a split `sample_tf_b1` when parts were cut
/// that way).
struct HostLinear {
    weight: Vec<f32>,
    d_in: usize,
    d_out: usize,
    bias: Option<Vec<f32>>,
}

impl HostLinear {
    fn new(l: &Linear) -> Self {
        let host = |t: TensorData| {
            t.convert::<f32>()
                .try_into_vec::<f32>()
                .expect("f32 after convert")
        };
        let [d_in, d_out] = l.weight.dims();
        HostLinear {
            weight: host(l.weight.val().into_data()),
            d_in,
            d_out,
            bias: l.bias.as_ref().map(|b| host(b.val().into_data())),
        }
    }
}

impl Part {
    /// The columns `cols` of each of `layers` (same `d_in`), side by side in that order.
    fn new(layers: &[&HostLinear], cols: Range<usize>, device: &Device) -> Self {
        let d_in = layers[0].d_in;
        let width = cols.len() * layers.len();
        let mut w = Vec::with_capacity(d_in * width);
        for r in 0..d_in {
            for l in layers {
                w.extend_from_slice(&l.weight[r * l.d_out + cols.start..r * l.d_out + cols.end]);
            }
        }
        let bias = layers
            .iter()
            .map(|l| l.bias.as_ref().map(|b| &b[cols.clone()]))
            .collect::<Option<Vec<_>>>()
            .map(|b| Tensor::from_data(TensorData::new(b.concat(), [width]), device));
        Part {
            weight: Tensor::from_data(TensorData::new(w, [d_in, width]), device),
            bias,
        }
    }

    /// Shapes: `x` `[B, T, d_in]` → `[B, T, cols]`.
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        linear(x, self.weight.clone(), self.bias.clone())
    }
}

/// A linear layer cut by output columns into parts, each computed on its own thread.
pub struct SplitLinear {
    parts: Vec<Part>,
}

impl SplitLinear {
    /// `l`'s columns in `parts` parts (at least one; sizes differ by at most one column).
    pub fn new(l: &Linear, parts: usize) -> Self {
        let (host, device) = (HostLinear::new(l), l.weight.device());
        SplitLinear {
            parts: shard_ranges(host.d_out, parts)
                .into_iter()
                .map(|r| Part::new(&[&host], r, &device))
                .collect(),
        }
    }

    /// `f(x · W + b)`, `f` applied element-wise to each part (e.g. the activation after the
    /// layer, so it runs on the parts' threads too).
    ///
    /// Shapes: `x` `[B, T, d_in]` → `[B, T, d_out]`.
    pub fn forward_then(
        &self,
        x: &Tensor<3>,
        f: impl Fn(Tensor<3>) -> Tensor<3> + Sync,
    ) -> Tensor<3> {
        join(on_threads(self.parts.iter().collect(), |p| {
            f(p.forward(x.clone()))
        }))
    }

    /// `x · W + b`.
    ///
    /// Shapes: `x` `[B, T, d_in]` → `[B, T, d_out]`.
    pub fn forward(&self, x: &Tensor<3>) -> Tensor<3> {
        self.forward_then(x, |y| y)
    }
}

impl SplitAttention {
    fn new(mha: &MultiHeadAttention, parts: usize) -> Self {
        let dk = mha.d_k;
        let device = mha.query.weight.device();
        let groups = shard_ranges(mha.n_heads, parts);
        let cols = |h: &Range<usize>| h.start * dk..h.end * dk;
        let (q, k, v) = (
            HostLinear::new(&mha.query),
            HostLinear::new(&mha.key),
            HostLinear::new(&mha.value),
        );
        SplitAttention {
            query: groups
                .iter()
                .map(|h| Part::new(&[&q], cols(h), &device))
                .collect(),
            key_value: groups
                .iter()
                .map(|h| Part::new(&[&k, &v], cols(h), &device))
                .collect(),
            output: SplitLinear::new(&mha.output, parts),
            heads: groups.iter().map(|h| h.len()).collect(),
            dk,
            min_float: mha.min_float,
            quiet_softmax: mha.quiet_softmax,
        }
    }

    /// Multi-head attention as `MultiHeadAttention::forward` computes it: per head group
    /// (one thread each) its projections, scores, softmax and context; then the output
    /// projection by columns.
    ///
    /// Shapes: `q_in` `[B, T, d]`, `kv_in` `[B, S, d]`, `mask` `[B, T, S]` → `[B, T, d]`.
    fn forward(
        &self,
        q_in: &Tensor<3>,
        kv_in: &Tensor<3>,
        mask: Option<&Tensor<3, Bool>>,
    ) -> Tensor<3> {
        let [b, t, _] = q_in.dims();
        let s = kv_in.dims()[1];
        let dk = self.dk;
        let context = on_threads((0..self.heads.len()).collect(), |g| {
            let n = self.heads[g];
            // [B, n, T, dk]
            let q = self.query[g]
                .forward(q_in.clone())
                .reshape([b, t, n, dk])
                .swap_dims(1, 2);
            // [B, n, S, dk] each
            let kv = self.key_value[g].forward(kv_in.clone());
            let k = kv.clone().slice_dim(2, 0..n * dk);
            let v = kv.slice_dim(2, n * dk..2 * n * dk);
            let heads = |x: Tensor<3>| x.reshape([b, s, n, dk]).swap_dims(1, 2);
            let (k, v) = (heads(k), heads(v));
            // [B, n, T, S]
            let mut scores = q.matmul(k.transpose()).div_scalar((dk as f32).sqrt());
            if let Some(m) = mask {
                scores = scores.mask_fill(m.clone().reshape([b, 1, t, s]), self.min_float);
            }
            let weights = if self.quiet_softmax {
                quiet_softmax(scores, 3)
            } else {
                softmax(scores, 3)
            };
            // [B, T, n · dk]
            weights.matmul(v).swap_dims(1, 2).reshape([b, t, n * dk])
        });
        self.output.forward(&join(context))
    }
}

impl<'a> SplitDecoder<'a> {
    /// `decoder`'s weights in `parts` parts per layer (at least one; heads and columns are
    /// cut as evenly as they divide).
    pub fn new(decoder: &'a TransformerDecoder, parts: usize) -> Self {
        // The copies of the layers are made on threads too (a sampler builds this per call).
        let layers = on_threads(decoder.layers.iter().collect(), |layer| SplitLayer {
            layer,
            self_attn: SplitAttention::new(&layer.self_attn, parts),
            cross_attn: SplitAttention::new(&layer.cross_attn, parts),
            ff_inner: SplitLinear::new(&layer.pwff.linear_inner, parts),
            ff_outer: SplitLinear::new(&layer.pwff.linear_outer, parts),
        });
        SplitDecoder { layers }
    }

    /// The decoder's forward, split.
    ///
    /// Shapes: `target` `[B, T, d]`, `memory` `[B, S, d]` → `[B, T, d]`.
    pub fn forward(
        &self,
        target: Tensor<3>,
        memory: Tensor<3>,
        masks: DecoderMasks<'_>,
    ) -> Tensor<3> {
        self.layers
            .iter()
            .fold(target, |x, layer| layer.forward(x, &memory, masks))
    }
}

impl SplitLayer<'_> {
    /// One decoder layer in burn's order of operations (`TransformerDecoderLayer::forward`):
    /// self-attention, cross-attention, feed-forward, each with its residual and layer norm
    /// (before the block when `norm_first`, after it otherwise).
    ///
    /// Shapes: `x` `[B, T, d]`, `memory` `[B, S, d]` → `[B, T, d]`.
    fn forward(&self, x: Tensor<3>, memory: &Tensor<3>, masks: DecoderMasks<'_>) -> Tensor<3> {
        let layer = self.layer;
        let pre = |norm: &LayerNorm, x: &Tensor<3>| {
            if layer.norm_first {
                norm.forward(x.clone())
            } else {
                x.clone()
            }
        };
        let post = |norm: &LayerNorm, x: Tensor<3>| {
            if layer.norm_first {
                x
            } else {
                norm.forward(x)
            }
        };
        let r = pre(&layer.norm_3, &x);
        let x = x + self.self_attn.forward(&r, &r, masks.target);
        let x = post(&layer.norm_1, x);
        let r = pre(&layer.norm_1, &x);
        let x = x + self.cross_attn.forward(&r, memory, masks.memory);
        let x = post(&layer.norm_2, x);
        let r = pre(&layer.norm_2, &x);
        let x = x + self.feed_forward(&r, &layer.pwff);
        post(&layer.norm_3, x)
    }

    /// The position-wise feed-forward block, each linear layer by columns (the activation
    /// applied to each part of the inner one).
    ///
    /// Shapes: `x` `[B, T, d]` → `[B, T, d]`.
    fn feed_forward(&self, x: &Tensor<3>, ff: &PositionWiseFeedForward) -> Tensor<3> {
        let hidden = self.ff_inner.forward_then(x, |h| ff.activation.forward(h));
        self.ff_outer.forward(&hidden)
    }
}

/// Parts along the last axis, in order (one part is returned as it is).
fn join(mut parts: Vec<Tensor<3>>) -> Tensor<3> {
    if parts.len() == 1 {
        return parts.pop().expect("one part");
    }
    Tensor::cat(parts, 2)
}
