//! The RL planner's policy network, evaluated here (trained in PyTorch Geometric by
//! `cimkit train rl`, `cimkit.rl.nets`): vertex and edge encoders, then RGCN - GAT - RGCN message
//! passing with residuals over the scene graph, and a head that gives every vertex an
//! acceleration. Same numbers as PyTorch to 1e-5 (tests/test_rl_policy.py).
//!
//! Layers, as PyG computes them (messages run from edge source j to target i):
//! - encoders: h = relu(W2 relu(W1 x + b1) + b2), e = relu(We a + be);
//! - RGCN: out_i = W_root x_i + b + sum over relations r of W_r mean_{j -r-> i} x_j (an empty
//!   neighbourhood contributes 0); h <- relu(out) + h;
//! - GAT (2 heads, averaged, edge features, self loops whose feature is the mean of the vertex's
//!   incoming ones): alpha_ij = softmax_j leaky_relu(a_s . W x_j + a_d . W x_i + a_e . W_e e_ji),
//!   out_i = mean over heads of sum_j alpha_ij W x_j, + b; h <- relu(out) + h;
//! - head: accel = lo + (tanh(W4 relu(W3 h + b3) + b4) + 1) (hi - lo) / 2;
//! - where the file names a speed governor tau: accel <- min(accel, (v_max - v) / tau), so that
//!   the policy never asks for more than reaching the speed limit within tau (docs/rl.md).
//!
//! File format `cimkit-rl-policy` v1: safetensors, its metadata naming the format, version,
//! architecture, sizes, input features (checked against the core's), acceleration range and,
//! optionally, the speed governor's `speed_governor` tau [s].

use std::collections::HashMap;

use safetensors::{Dtype, SafeTensors};

use super::graph::{SceneGraph, EDGE_FEATURES, NODE_FEATURES, NODE_SCALES};
use crate::error::Error;

pub const FORMAT: &str = "cimkit-rl-policy";
pub const VERSION: &str = "1";
pub const ARCHITECTURE: &str = "encoders+rgcn+gat+rgcn";
/// Relations of the scene graph's edges (`SAME_LANE`, `CROSSING`).
pub const RELATIONS: usize = 2;
const LEAKY_SLOPE: f32 = 0.2;
/// The vertex features the speed governor reads (positions in NODE_FEATURES, checked in a test).
const SPEED: usize = 0;
const V_MAX: usize = 4;
/// The shipped policy's file, embedded in the library.
pub const BUILTIN: &[u8] = include_bytes!("../../models/rl-policy.safetensors");

fn model_error(m: String) -> Error {
    Error::Model(format!("rl policy: {m}"))
}

/// A dense layer, weights input-major (in x out) so the inner loop runs over the outputs.
#[derive(Debug, Clone)]
struct Linear {
    inputs: usize,
    outputs: usize,
    w: Vec<f32>,
    b: Vec<f32>,
}

impl Linear {
    /// From PyTorch's layout (out x in) and an optional bias.
    fn new(weight: &[f32], bias: Option<&[f32]>, outputs: usize, inputs: usize) -> Self {
        let mut w = vec![0.0; inputs * outputs];
        for o in 0..outputs {
            for k in 0..inputs {
                w[k * outputs + o] = weight[o * inputs + k];
            }
        }
        Self { inputs, outputs, w, b: bias.map_or_else(|| vec![0.0; outputs], <[f32]>::to_vec) }
    }

    /// y = W x + b for each of the `x.len() / inputs` rows of x.
    fn forward(&self, x: &[f32]) -> Vec<f32> {
        #[cfg(target_arch = "x86_64")]
        if crate::cpu::avx2() {
            // SAFETY: the CPU has AVX2 (checked at run time, once).
            return unsafe { self.forward_avx2(x) };
        }
        self.forward_portable(x)
    }

    /// The same arithmetic compiled for AVX2: eight lanes a register instead of four, the same
    /// operations in the same order on each (no fused multiply-add), so the same results.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn forward_avx2(&self, x: &[f32]) -> Vec<f32> {
        self.forward_portable(x)
    }

    #[inline(always)]
    fn forward_portable(&self, x: &[f32]) -> Vec<f32> {
        let n = x.len() / self.inputs;
        let mut y = Vec::with_capacity(n * self.outputs);
        for row in x.chunks_exact(self.inputs) {
            y.extend_from_slice(&self.b);
            let start = y.len() - self.outputs;
            let out = &mut y[start..];
            for (k, &xk) in row.iter().enumerate() {
                if xk != 0.0 {
                    let wk = &self.w[k * self.outputs..(k + 1) * self.outputs];
                    out.iter_mut().zip(wk).for_each(|(o, w)| *o += xk * w);
                }
            }
        }
        y
    }
}

fn relu(v: &mut [f32]) {
    v.iter_mut().for_each(|x| *x = x.max(0.0));
}

/// h <- relu(out) + h.
fn residual(h: &mut [f32], out: &[f32]) {
    h.iter_mut().zip(out).for_each(|(h, o)| *h += o.max(0.0));
}

#[derive(Debug, Clone)]
struct Rgcn {
    relations: Vec<Linear>,
    root: Linear,
}

impl Rgcn {
    fn forward(&self, x: &[f32], g: &SceneGraph) -> Vec<f32> {
        let d = self.root.inputs;
        let n = x.len() / d;
        let mut out = self.root.forward(x);
        for (r, w) in self.relations.iter().enumerate() {
            let mut mean = vec![0.0f32; n * d];
            let mut count = vec![0u32; n];
            for k in (0..g.src.len()).filter(|&k| g.edge_type[k] as usize == r) {
                let (j, i) = (g.src[k] as usize, g.dst[k] as usize);
                count[i] += 1;
                mean[i * d..(i + 1) * d].iter_mut().zip(&x[j * d..(j + 1) * d]).for_each(|(m, v)| *m += v);
            }
            for (i, &c) in count.iter().enumerate().filter(|(_, &c)| c > 0) {
                mean[i * d..(i + 1) * d].iter_mut().for_each(|m| *m /= c as f32);
            }
            // Rows without neighbours stay 0 and add nothing; W_r has no bias.
            out.iter_mut().zip(w.forward(&mean)).for_each(|(o, v)| *o += v);
        }
        out
    }
}

#[derive(Debug, Clone)]
struct Gat {
    heads: usize,
    channels: usize,
    lin: Linear,
    att_src: Vec<f32>,
    att_dst: Vec<f32>,
    /// a_e . W_e folded per head: the edge term of the attention is linear in e.
    att_edge: Vec<Vec<f32>>,
    bias: Vec<f32>,
}

impl Gat {
    fn forward(&self, x: &[f32], e: &[f32], g: &SceneGraph) -> Vec<f32> {
        let (hh, c) = (self.heads, self.channels);
        let n = x.len() / self.lin.inputs;
        let de = self.att_edge[0].len();
        let xs = self.lin.forward(x); // n x (H C)
        let score = |v: &[f32], att: &[f32], node: usize, h: usize| -> f32 {
            v[node * hh * c + h * c..node * hh * c + (h + 1) * c]
                .iter()
                .zip(&att[h * c..(h + 1) * c])
                .map(|(a, b)| a * b)
                .sum()
        };
        // Edges without self loops, then one self loop per vertex with the mean incoming feature.
        let mut src: Vec<usize> = Vec::new();
        let mut dst: Vec<usize> = Vec::new();
        let mut attr: Vec<f32> = Vec::new();
        let mut loop_attr = vec![0.0f32; n * de];
        let mut incoming = vec![0u32; n];
        for k in 0..g.src.len() {
            let (j, i) = (g.src[k] as usize, g.dst[k] as usize);
            if i == j {
                continue; // PyG removes self loops first, then adds one per vertex
            }
            let ek = &e[k * de..(k + 1) * de];
            incoming[i] += 1;
            loop_attr[i * de..(i + 1) * de].iter_mut().zip(ek).for_each(|(l, v)| *l += v);
            src.push(j);
            dst.push(i);
            attr.extend_from_slice(ek);
        }
        for i in 0..n {
            if incoming[i] > 0 {
                loop_attr[i * de..(i + 1) * de].iter_mut().for_each(|l| *l /= incoming[i] as f32);
            }
            src.push(i);
            dst.push(i);
            attr.extend_from_slice(&loop_attr[i * de..(i + 1) * de]);
        }
        let m = src.len();
        let mut alpha = vec![0.0f32; m * hh];
        for k in 0..m {
            let ek = &attr[k * de..(k + 1) * de];
            for h in 0..hh {
                let a_e: f32 = ek.iter().zip(&self.att_edge[h]).map(|(a, b)| a * b).sum();
                let a = score(&xs, &self.att_src, src[k], h) + score(&xs, &self.att_dst, dst[k], h) + a_e;
                alpha[k * hh + h] = if a > 0.0 { a } else { LEAKY_SLOPE * a };
            }
        }
        // Softmax over each vertex's incoming edges, per head (max subtracted, as PyG does).
        let mut max = vec![f32::NEG_INFINITY; n * hh];
        for k in 0..m {
            for h in 0..hh {
                max[dst[k] * hh + h] = max[dst[k] * hh + h].max(alpha[k * hh + h]);
            }
        }
        let mut sum = vec![0.0f32; n * hh];
        for k in 0..m {
            for h in 0..hh {
                let v = (alpha[k * hh + h] - max[dst[k] * hh + h]).exp();
                alpha[k * hh + h] = v;
                sum[dst[k] * hh + h] += v;
            }
        }
        let mut out = vec![0.0f32; n * hh * c];
        for k in 0..m {
            let (j, i) = (src[k], dst[k]);
            for h in 0..hh {
                let w = alpha[k * hh + h] / (sum[i * hh + h] + 1e-16);
                let from = &xs[j * hh * c + h * c..j * hh * c + (h + 1) * c];
                out[i * hh * c + h * c..i * hh * c + (h + 1) * c].iter_mut().zip(from).for_each(|(o, v)| *o += w * v);
            }
        }
        // Heads averaged, then the bias.
        let mut y = vec![0.0f32; n * c];
        for i in 0..n {
            for h in 0..hh {
                y[i * c..(i + 1) * c]
                    .iter_mut()
                    .zip(&out[i * hh * c + h * c..i * hh * c + (h + 1) * c])
                    .for_each(|(y, v)| *y += v);
            }
            y[i * c..(i + 1) * c].iter_mut().zip(&self.bias).for_each(|(y, b)| *y = *y / hh as f32 + b);
        }
        y
    }
}

/// The trained actor: an acceleration for every vertex of a scene graph.
#[derive(Debug, Clone)]
pub struct Policy {
    node1: Linear,
    node2: Linear,
    edge: Linear,
    rgcn1: Rgcn,
    gat: Gat,
    rgcn2: Rgcn,
    head1: Linear,
    head2: Linear,
    /// The range the head's tanh is mapped onto [m/s^2].
    pub accel_range: [f64; 2],
    /// tau [s] of the speed governor min(accel, (v_max - v) / tau); None: no governor.
    pub speed_governor: Option<f64>,
}

/// The tensors of a file by name, as f32, with their shapes.
struct Tensors(HashMap<String, (Vec<usize>, Vec<f32>)>);

impl Tensors {
    fn get(&self, name: &str, shape: &[usize]) -> Result<&[f32], Error> {
        let (s, v) = self.0.get(name).ok_or_else(|| model_error(format!("tensor '{name}' is missing")))?;
        if s != shape {
            return Err(model_error(format!("tensor '{name}' has shape {s:?}, expected {shape:?}")));
        }
        Ok(v)
    }
}

fn metadata_list(meta: &HashMap<String, String>, key: &str) -> Result<Vec<String>, Error> {
    let raw = meta.get(key).ok_or_else(|| model_error(format!("metadata lacks '{key}'")))?;
    serde_json::from_str(raw).map_err(|e| model_error(format!("metadata '{key}' is not a JSON list of names: {e}")))
}

fn metadata_number(meta: &HashMap<String, String>, key: &str) -> Result<f64, Error> {
    let raw = meta.get(key).ok_or_else(|| model_error(format!("metadata lacks '{key}'")))?;
    raw.parse().map_err(|_| model_error(format!("metadata '{key}' = {raw:?} is not a number")))
}

impl Policy {
    /// Reads a `cimkit-rl-policy` file (safetensors), checking its metadata and every tensor.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, Error> {
        let (_, header) =
            SafeTensors::read_metadata(bytes).map_err(|e| model_error(format!("not a safetensors file: {e}")))?;
        let meta = header.metadata().clone().ok_or_else(|| model_error("no metadata: not a cimkit policy".into()))?;
        let field = |k: &str| meta.get(k).map_or("<missing>", String::as_str);
        if field("format") != FORMAT || field("version") != VERSION {
            return Err(model_error(format!(
                "format {:?} version {:?} is not {FORMAT:?} version {VERSION}",
                field("format"),
                field("version")
            )));
        }
        if field("architecture") != ARCHITECTURE {
            return Err(model_error(format!(
                "architecture {:?}, this cimkit runs {ARCHITECTURE:?}",
                field("architecture")
            )));
        }
        for (key, ours) in [("node_features", &NODE_FEATURES[..]), ("edge_features", &EDGE_FEATURES[..])] {
            let theirs = metadata_list(&meta, key)?;
            if theirs.iter().map(String::as_str).ne(ours.iter().copied()) {
                return Err(model_error(format!("{key} {theirs:?}, this cimkit's graph has {ours:?}")));
            }
        }
        let size = |k: &str| -> Result<usize, Error> {
            let v = metadata_number(&meta, k)?;
            if !((1.0..=4096.0).contains(&v) && v.fract() == 0.0) {
                return Err(model_error(format!("metadata '{k}' = {v} is not a size")));
            }
            Ok(v as usize)
        };
        let (hidden, edge_hidden, heads) = (size("hidden")?, size("edge_hidden")?, size("heads")?);
        let (lo, hi) = (metadata_number(&meta, "accel_min")?, metadata_number(&meta, "accel_max")?);
        if !(lo.is_finite() && hi.is_finite() && lo < 0.0 && hi > 0.0) {
            return Err(model_error(format!("accel range [{lo}, {hi}] must bracket 0")));
        }
        let speed_governor = match meta.get("speed_governor") {
            None => None,
            Some(_) => {
                let tau = metadata_number(&meta, "speed_governor")?;
                if !(tau.is_finite() && tau > 0.0) {
                    return Err(model_error(format!("speed_governor {tau} s is not a positive time")));
                }
                Some(tau)
            }
        };
        let file = SafeTensors::deserialize(bytes).map_err(|e| model_error(format!("not a safetensors file: {e}")))?;
        let mut tensors = HashMap::new();
        for (name, view) in file.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(model_error(format!("tensor '{name}' is {:?}, expected F32", view.dtype())));
            }
            let v: Vec<f32> =
                view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            if v.iter().any(|x| !x.is_finite()) {
                return Err(model_error(format!("tensor '{name}' has a non-finite weight")));
            }
            tensors.insert(name, (view.shape().to_vec(), v));
        }
        let t = Tensors(tensors);
        let (nf, ef, hd, eh) = (NODE_FEATURES.len(), EDGE_FEATURES.len(), hidden, edge_hidden);
        let linear = |w: &str, b: Option<&str>, out: usize, inp: usize| -> Result<Linear, Error> {
            let bias = b.map(|b| t.get(b, &[out])).transpose()?;
            Ok(Linear::new(t.get(w, &[out, inp])?, bias, out, inp))
        };
        let rgcn = |p: &str| -> Result<Rgcn, Error> {
            let w = t.get(&format!("{p}.weight"), &[RELATIONS, hd, hd])?;
            // PyG keeps W_r as in x out: transposed into our (out x in) constructor's layout.
            let relations = (0..RELATIONS)
                .map(|r| {
                    let wr = &w[r * hd * hd..(r + 1) * hd * hd];
                    let torch: Vec<f32> = (0..hd * hd).map(|k| wr[(k % hd) * hd + k / hd]).collect();
                    Linear::new(&torch, None, hd, hd)
                })
                .collect();
            let root = t.get(&format!("{p}.root"), &[hd, hd])?;
            let root_t: Vec<f32> = (0..hd * hd).map(|k| root[(k % hd) * hd + k / hd]).collect();
            let root = Linear::new(&root_t, Some(t.get(&format!("{p}.bias"), &[hd])?), hd, hd);
            Ok(Rgcn { relations, root })
        };
        let lin_edge = t.get("body.gat.lin_edge.weight", &[heads * hd, eh])?;
        let att_edge_raw = t.get("body.gat.att_edge", &[1, heads, hd])?;
        let att_edge = (0..heads)
            .map(|h| {
                (0..eh)
                    .map(|k| (0..hd).map(|c| att_edge_raw[h * hd + c] * lin_edge[(h * hd + c) * eh + k]).sum())
                    .collect()
            })
            .collect();
        let gat = Gat {
            heads,
            channels: hd,
            lin: linear("body.gat.lin.weight", None, heads * hd, hd)?,
            att_src: t.get("body.gat.att_src", &[1, heads, hd])?.to_vec(),
            att_dst: t.get("body.gat.att_dst", &[1, heads, hd])?.to_vec(),
            att_edge,
            bias: t.get("body.gat.bias", &[hd])?.to_vec(),
        };
        Ok(Self {
            node1: linear("body.node.0.weight", Some("body.node.0.bias"), hd, nf)?,
            node2: linear("body.node.2.weight", Some("body.node.2.bias"), hd, hd)?,
            edge: linear("body.edge.0.weight", Some("body.edge.0.bias"), eh, ef)?,
            rgcn1: rgcn("body.rgcn1")?,
            gat,
            rgcn2: rgcn("body.rgcn2")?,
            head1: linear("head.0.weight", Some("head.0.bias"), hd, hd)?,
            head2: linear("head.2.weight", Some("head.2.bias"), 1, hd)?,
            accel_range: [lo, hi],
            speed_governor,
        })
    }

    /// A policy file on disk.
    pub fn from_file(path: &std::path::Path) -> Result<Self, Error> {
        let bytes = std::fs::read(path).map_err(|e| model_error(format!("cannot read {}: {e}", path.display())))?;
        Self::from_safetensors(&bytes).map_err(|e| Error::Model(format!("{}: {e}", path.display())))
    }

    /// The policy shipped in the package (trained by `cimkit train rl`).
    pub fn builtin() -> Self {
        Self::from_safetensors(BUILTIN).expect("the shipped policy is valid")
    }

    /// An acceleration for every vertex [m/s^2] (the CAVs' are the policy's; others ignored).
    pub fn accelerations(&self, g: &SceneGraph) -> Vec<f32> {
        let x: Vec<f32> = g.x.iter().flatten().copied().collect();
        let mut h = self.node1.forward(&x);
        relu(&mut h);
        let mut h = self.node2.forward(&h);
        relu(&mut h);
        let ea: Vec<f32> = g.edge_attr.iter().flatten().copied().collect();
        let mut e = self.edge.forward(&ea);
        relu(&mut e);
        let out = self.rgcn1.forward(&h, g);
        residual(&mut h, &out);
        let out = self.gat.forward(&h, &e, g);
        residual(&mut h, &out);
        let out = self.rgcn2.forward(&h, g);
        residual(&mut h, &out);
        let mut z = self.head1.forward(&h);
        relu(&mut z);
        let [lo, hi] = self.accel_range.map(|v| v as f32);
        let mut a: Vec<f32> =
            self.head2.forward(&z).into_iter().map(|u| lo + (u.tanh() + 1.0) * 0.5 * (hi - lo)).collect();
        if let Some(tau) = self.speed_governor {
            for (a, x) in a.iter_mut().zip(&g.x) {
                let (v, v_max) = (x[SPEED] * NODE_SCALES[SPEED] as f32, x[V_MAX] * NODE_SCALES[V_MAX] as f32);
                *a = a.min((v_max - v) / tau as f32);
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_governor_reads_the_speed_and_the_limit() {
        assert_eq!((NODE_FEATURES[SPEED], NODE_FEATURES[V_MAX]), ("speed", "v_max"));
    }

    #[test]
    fn the_shipped_policy_is_governed_and_a_bad_governor_is_refused() {
        // The shipped policy is the teacher-free trainer's, governed at 0.5 s (docs/rl.md).
        assert_eq!(Policy::builtin().speed_governor, Some(0.5));
        let (n, rest) = BUILTIN.split_at(8);
        let size = u64::from_le_bytes(n.try_into().unwrap()) as usize;
        let mut header: serde_json::Value = serde_json::from_slice(&rest[..size]).unwrap();
        // Without the key there is no governor; a bad one is refused by name.
        let cases = [
            (Some("1"), Ok(Some(1.0))),
            (None, Ok(None)),
            (Some("0"), Err(())),
            (Some("-1"), Err(())),
            (Some("soon"), Err(())),
        ];
        for (tau, expected) in cases {
            let meta = header["__metadata__"].as_object_mut().unwrap();
            match tau {
                Some(t) => meta.insert("speed_governor".into(), t.into()),
                None => meta.remove("speed_governor"),
            };
            let mut raw = serde_json::to_vec(&header).unwrap();
            raw.resize(raw.len().next_multiple_of(8), b' ');
            let file = [&(raw.len() as u64).to_le_bytes()[..], &raw, &rest[size..]].concat();
            match (Policy::from_safetensors(&file), expected) {
                (Ok(p), Ok(want)) => assert_eq!(p.speed_governor, want, "{tau:?}"),
                (Err(e), Err(())) => assert!(e.to_string().contains("speed_governor"), "{tau:?}: {e}"),
                (got, want) => panic!("{tau:?}: {:?} where {want:?} was expected", got.map(|p| p.speed_governor)),
            }
        }
    }
}
