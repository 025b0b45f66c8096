//! The building blocks of the action head, named as GR00T (and diffusers under it) name them,
//! so that a checkpoint's tensors land where they belong.

use std::cell::Cell;

use tch::{Kind, Tensor, nn};

thread_local! {
    /// The element type matrix products run in (see [`with_compute_kind`]).
    static COMPUTE_KIND: Cell<Option<Kind>> = const { Cell::new(None) };
}

/// Runs `f` with the matrix products (linear and per-embodiment layers, attention,
/// convolutions) in `kind`, e.g. bfloat16: their inputs and weights are cast to it and their
/// results cast back, so norms, residuals and the loss stay in the parameters' float32 and the
/// gradients reach the float32 parameters (what torch's autocast does, with the dtype chosen
/// here: tch 0.26's `autocast` cannot pick bfloat16). `None`: everything in the parameters' type.
pub fn with_compute_kind<T>(kind: Option<Kind>, f: impl FnOnce() -> T) -> T {
    struct Restore(Option<Kind>);
    impl Drop for Restore {
        fn drop(&mut self) {
            COMPUTE_KIND.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(COMPUTE_KIND.with(|c| c.replace(kind)));
    f()
}

/// The reduced type to compute in, when one is set and differs from `of`.
pub(crate) fn reduced_kind(of: Kind) -> Option<Kind> {
    COMPUTE_KIND.with(Cell::get).filter(|k| *k != of)
}

/// Where parameters are created: for real (initialised), or as uninitialised storage when only
/// their names and shapes matter (`policy info` on the 1-billion-parameter config).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Materialize {
    Initialised,
    ShapesOnly,
}

/// A parameter path plus how to create what is under it.
#[derive(Clone)]
pub(crate) struct Params<'a> {
    pub path: nn::Path<'a>,
    pub mode: Materialize,
}

/// How one parameter starts.
#[derive(Clone, Copy)]
pub(crate) enum Init {
    Zeros,
    Ones,
    Normal(f64),
    /// PyTorch's `nn.Linear` default for a weight of this fan-in: U(−1/√fan_in, 1/√fan_in)
    /// (also its bias's).
    LinearDefault(i64),
}

impl<'a> Params<'a> {
    pub fn new(path: nn::Path<'a>, mode: Materialize) -> Self {
        Self { path, mode }
    }

    pub fn sub(&self, name: impl ToString) -> Params<'a> {
        Params {
            path: self.path.sub(name.to_string()),
            mode: self.mode,
        }
    }

    pub fn var(&self, name: &str, dims: &[i64], init: Init) -> Tensor {
        if self.mode == Materialize::ShapesOnly {
            let empty = Tensor::empty(dims, (self.path.kind(), self.path.device()));
            return self.path.add(name, empty, true);
        }
        let init = match init {
            Init::Zeros => nn::Init::Const(0.0),
            Init::Ones => nn::Init::Const(1.0),
            Init::Normal(std) => nn::Init::Randn {
                mean: 0.0,
                stdev: std,
            },
            Init::LinearDefault(fan_in) => {
                let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
                nn::Init::Uniform {
                    lo: -bound,
                    up: bound,
                }
            }
        };
        self.path.var(name, dims, init)
    }
}

/// `nn.Linear(in, out)`: `weight` (out × in) and `bias`.
#[derive(Debug)]
pub(crate) struct Linear {
    pub weight: Tensor,
    pub bias: Option<Tensor>,
}

impl Linear {
    pub fn new(p: &Params, name: &str, input: i64, output: i64) -> Self {
        Self::with_init(p, name, input, output, Init::LinearDefault(input))
    }

    /// With every weight and bias starting at `init` (`Zeros` for a zero-initialised branch).
    pub fn with_init(p: &Params, name: &str, input: i64, output: i64, init: Init) -> Self {
        let p = p.sub(name);
        Self {
            weight: p.var("weight", &[output, input], init),
            bias: Some(p.var("bias", &[output], init)),
        }
    }

    pub fn forward(&self, xs: &Tensor) -> Tensor {
        match reduced_kind(xs.kind()) {
            Some(k) => xs
                .to_kind(k)
                .linear(
                    &self.weight.to_kind(k),
                    self.bias.as_ref().map(|b| b.to_kind(k)).as_ref(),
                )
                .to_kind(xs.kind()),
            None => xs.linear(&self.weight, self.bias.as_ref()),
        }
    }
}

/// `nn.LayerNorm`: with `weight` and `bias` when `affine`, else none (GR00T's DiT norms).
#[derive(Debug)]
pub(crate) struct LayerNorm {
    affine: Option<(Tensor, Tensor)>,
    dim: i64,
    eps: f64,
}

impl LayerNorm {
    pub fn new(p: &Params, name: &str, dim: i64, eps: f64, affine: bool) -> Self {
        let affine = affine.then(|| {
            let p = p.sub(name);
            (
                p.var("weight", &[dim], Init::Ones),
                p.var("bias", &[dim], Init::Zeros),
            )
        });
        Self { affine, dim, eps }
    }

    pub fn forward(&self, xs: &Tensor) -> Tensor {
        let (w, b) = match &self.affine {
            Some((w, b)) => (Some(w), Some(b)),
            None => (None, None),
        };
        xs.layer_norm([self.dim], w, b, self.eps, true)
    }
}

/// `CategorySpecificLinear`: one weight per embodiment, stored (in, out): `x @ W[cat] + b[cat]`.
#[derive(Debug)]
pub(crate) struct CategoryLinear {
    w: Tensor,
    b: Tensor,
}

impl CategoryLinear {
    /// `std`: the weights' initial standard deviation (GR00T: 0.02).
    pub fn new(p: &Params, name: &str, categories: i64, input: i64, output: i64, std: f64) -> Self {
        let p = p.sub(name);
        Self {
            w: p.var("W", &[categories, input, output], Init::Normal(std)),
            b: p.var("b", &[categories, output], Init::Zeros),
        }
    }

    /// `xs`: B × T × in, `category`: B (int64).
    pub fn forward(&self, xs: &Tensor, category: &Tensor) -> Tensor {
        let w = self.w.index_select(0, category);
        let b = self.b.index_select(0, category).unsqueeze(1);
        match reduced_kind(xs.kind()) {
            Some(k) => xs.to_kind(k).bmm(&w.to_kind(k)).to_kind(xs.kind()) + b,
            None => xs.bmm(&w) + b,
        }
    }
}

/// `CategorySpecificMLP`: `layer2(relu(layer1(x)))`.
#[derive(Debug)]
pub(crate) struct CategoryMlp {
    layer1: CategoryLinear,
    layer2: CategoryLinear,
}

impl CategoryMlp {
    /// Sizes are (categories, input, hidden, output); `std` as in [`CategoryLinear::new`].
    pub fn new(p: &Params, name: &str, sizes: [i64; 4], std: f64) -> Self {
        let [categories, input, hidden, output] = sizes;
        let p = p.sub(name);
        Self {
            layer1: CategoryLinear::new(&p, "layer1", categories, input, hidden, std),
            layer2: CategoryLinear::new(&p, "layer2", categories, hidden, output, std),
        }
    }

    pub fn forward(&self, xs: &Tensor, category: &Tensor) -> Tensor {
        self.layer2
            .forward(&self.layer1.forward(xs, category).relu(), category)
    }
}

/// Sinusoids of `t` (any shape) in `channels` channels: frequencies `exp(−ln(10⁴)·i / (half −
/// shift))`, `[sin, cos]`, or `[cos, sin]` when `cos_first`. With shift 1 and cos first it is
/// diffusers' `Timesteps(flip_sin_to_cos=True, downscale_freq_shift=1)` (the DiT's time code);
/// with shift 0, sin first, GR00T's `SinusoidalPositionalEncoding` (the action encoder's).
pub(crate) fn sinusoids(t: &Tensor, channels: i64, shift: f64, cos_first: bool) -> Tensor {
    let half = channels / 2;
    let exponent = Tensor::arange(half, (Kind::Float, t.device()))
        * (-(10_000f64.ln()) / (half as f64 - shift));
    let angles = t.to_kind(Kind::Float).unsqueeze(-1) * exponent.exp();
    let (sin, cos) = (angles.sin(), angles.cos());
    if cos_first {
        Tensor::cat(&[cos, sin], -1)
    } else {
        Tensor::cat(&[sin, cos], -1)
    }
}

/// diffusers' `FeedForward` with `gelu-approximate`: `net.0.proj` (dim → 4·dim), tanh-GELU,
/// dropout, `net.2` (4·dim → dim), dropout.
#[derive(Debug)]
pub(crate) struct FeedForward {
    proj_in: Linear,
    proj_out: Linear,
    dropout: f64,
}

impl FeedForward {
    pub fn new(p: &Params, dim: i64, dropout: f64) -> Self {
        let p = p.sub("ff").sub("net");
        Self {
            proj_in: Linear::new(&p.sub("0"), "proj", dim, 4 * dim),
            proj_out: Linear::new(&p, "2", 4 * dim, dim),
            dropout,
        }
    }

    pub fn forward(&self, xs: &Tensor, train: bool) -> Tensor {
        let h = self
            .proj_in
            .forward(xs)
            .gelu("tanh")
            .dropout(self.dropout, train);
        self.proj_out.forward(&h).dropout(self.dropout, train)
    }
}

/// Splits the last dimension into heads: B × T × (h·d) → B × h × T × d.
pub(crate) fn split_heads(xs: &Tensor, heads: i64) -> Tensor {
    let (b, t, c) = xs.size3().expect("B × T × C");
    xs.view([b, t, heads, c / heads]).transpose(1, 2)
}

/// B × h × T × d → B × T × (h·d).
pub(crate) fn merge_heads(xs: &Tensor) -> Tensor {
    let (b, h, t, d) = xs.size4().expect("B × h × T × d");
    xs.transpose(1, 2).reshape([b, t, h * d])
}

/// Scaled dot-product attention of split-head `queries` to keys `k` and values `v`, heads
/// merged again; `mask` (B × S, true = attend) hides keys.
pub(crate) fn attend(queries: &Tensor, k: &Tensor, v: &Tensor, mask: Option<&Tensor>) -> Tensor {
    let mask = mask.map(|m| m.to_kind(Kind::Bool).unsqueeze(1).unsqueeze(1));
    let out = match reduced_kind(queries.kind()) {
        Some(r) => Tensor::scaled_dot_product_attention(
            &queries.to_kind(r),
            &k.to_kind(r),
            &v.to_kind(r),
            mask,
            0.0,
            false,
            None,
            false,
        )
        .to_kind(queries.kind()),
        None => Tensor::scaled_dot_product_attention(queries, k, v, mask, 0.0, false, None, false),
    };
    merge_heads(&out)
}

/// diffusers' `Attention`: `to_q`, `to_k`, `to_v` (with bias) and `to_out.0`; keys and values
/// come from `kv_dim`-wide tokens (the backbone's for cross-attention, the block's own for
/// self-attention).
#[derive(Debug)]
pub(crate) struct Attention {
    pub to_q: Linear,
    to_k: Linear,
    to_v: Linear,
    to_out: Linear,
    pub heads: i64,
}

impl Attention {
    pub fn new(p: &Params, dim: i64, kv_dim: i64, heads: i64, head_dim: i64) -> Self {
        let inner = heads * head_dim;
        Self {
            to_q: Linear::new(p, "to_q", dim, inner),
            to_k: Linear::new(p, "to_k", kv_dim, inner),
            to_v: Linear::new(p, "to_v", kv_dim, inner),
            to_out: Linear::new(&p.sub("to_out"), "0", inner, dim),
            heads,
        }
    }

    /// Queries (split into heads) of `xs`.
    pub fn queries(&self, xs: &Tensor) -> Tensor {
        split_heads(&self.to_q.forward(xs), self.heads)
    }

    /// Keys and values (split into heads) of `source` tokens.
    pub fn keys_values(&self, source: &Tensor) -> (Tensor, Tensor) {
        (
            split_heads(&self.to_k.forward(source), self.heads),
            split_heads(&self.to_v.forward(source), self.heads),
        )
    }

    /// Attention of `queries` (from [`Self::queries`]) to `source`, before the output
    /// projection; `mask` (B × S, true = attend) hides padding.
    pub fn attend(&self, queries: &Tensor, source: &Tensor, mask: Option<&Tensor>) -> Tensor {
        let (k, v) = self.keys_values(source);
        attend(queries, &k, &v, mask)
    }

    pub fn project_out(&self, xs: &Tensor) -> Tensor {
        self.to_out.forward(xs)
    }

    pub fn forward(&self, xs: &Tensor, source: &Tensor, mask: Option<&Tensor>) -> Tensor {
        self.project_out(&self.attend(&self.queries(xs), source, mask))
    }
}

/// A pre-norm block with affine LayerNorms (`vl_self_attention.transformer_blocks.{i}`):
/// `x += attn1(norm1(x))`, `x += ff(norm3(x))`.
#[derive(Debug)]
pub(crate) struct SelfAttentionBlock {
    norm1: LayerNorm,
    attn1: Attention,
    norm3: LayerNorm,
    ff: FeedForward,
    dropout: f64,
}

impl SelfAttentionBlock {
    pub fn new(p: &Params, heads: i64, head_dim: i64, dropout: f64) -> Self {
        let dim = heads * head_dim;
        Self {
            norm1: LayerNorm::new(p, "norm1", dim, 1e-5, true),
            attn1: Attention::new(&p.sub("attn1"), dim, dim, heads, head_dim),
            norm3: LayerNorm::new(p, "norm3", dim, 1e-5, true),
            ff: FeedForward::new(p, dim, dropout),
            dropout,
        }
    }

    pub fn forward(&self, xs: &Tensor, mask: Option<&Tensor>, train: bool) -> Tensor {
        let n = self.norm1.forward(xs);
        let xs = xs
            + self
                .attn1
                .forward(&n, &n, mask)
                .dropout(self.dropout, train);
        &xs + self.ff.forward(&self.norm3.forward(&xs), train)
    }
}
