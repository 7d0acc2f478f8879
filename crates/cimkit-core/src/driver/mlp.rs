//! Small dense networks evaluated in f32: the driver model's MLPs. Weights are kept input-major
//! (in x out) so that the inner loop runs over the outputs and vectorises.

use crate::error::Error;

/// Widest layer supported [-]; the driver model's are 16 wide.
pub const MAX_WIDTH: usize = 64;

#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    pub inputs: usize,
    pub outputs: usize,
    /// weight[k * outputs + o]: from input k to output o.
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl Dense {
    /// From PyTorch's layout: `weight[o][k]` (out x in) and `bias[o]`.
    pub fn from_torch(weight: &[Vec<f64>], bias: &[f64]) -> Result<Self, Error> {
        let outputs = weight.len();
        let inputs = weight.first().map_or(0, Vec::len);
        if outputs == 0 || inputs == 0 || outputs > MAX_WIDTH || inputs > MAX_WIDTH {
            return Err(Error::Model(format!("layer of {outputs} x {inputs}: each side must be 1..={MAX_WIDTH}")));
        }
        if weight.iter().any(|row| row.len() != inputs) || bias.len() != outputs {
            return Err(Error::Model(format!(
                "layer of {outputs} x {inputs}: ragged weight rows or {} biases",
                bias.len()
            )));
        }
        if weight.iter().flatten().chain(bias).any(|w| !w.is_finite()) {
            return Err(Error::Model("layer has a non-finite weight".into()));
        }
        let mut w = vec![0.0f32; inputs * outputs];
        for (o, row) in weight.iter().enumerate() {
            for (k, &x) in row.iter().enumerate() {
                w[k * outputs + o] = x as f32;
            }
        }
        Ok(Self { inputs, outputs, weight: w, bias: bias.iter().map(|&b| b as f32).collect() })
    }

    #[inline]
    fn apply(&self, x: &[f32], out: &mut [f32], relu: bool) {
        let out = &mut out[..self.outputs];
        out.copy_from_slice(&self.bias);
        for (k, &xk) in x[..self.inputs].iter().enumerate() {
            let w = &self.weight[k * self.outputs..(k + 1) * self.outputs];
            for (o, wo) in out.iter_mut().zip(w) {
                *o += wo * xk;
            }
        }
        if relu {
            for o in out.iter_mut() {
                *o = o.max(0.0);
            }
        }
    }
}

/// Input normalisation ((x - offset) / scale) followed by dense layers with ReLU between them
/// and one linear output.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    offset: Vec<f32>,
    inv_scale: Vec<f32>,
    layers: Vec<Dense>,
    /// The driver model's shape (n -> 16 -> 16 -> 1) with fixed-size rows, which the compiler
    /// unrolls and vectorises: the prediction spends most of its time here.
    two_by_16: Option<TwoBy16>,
}

const W: usize = 16;

#[derive(Debug, Clone, PartialEq)]
struct TwoBy16 {
    w1: Vec<[f32; W]>,
    b1: [f32; W],
    w2: [[f32; W]; W],
    b2: [f32; W],
    w3: [f32; W],
    b3: f32,
}

impl TwoBy16 {
    fn of(layers: &[Dense]) -> Option<Self> {
        let [l1, l2, l3] = layers else { return None };
        if l1.outputs != W || l2.inputs != W || l2.outputs != W || l3.inputs != W {
            return None;
        }
        let row = |v: &[f32]| -> [f32; W] { v.try_into().unwrap() };
        Some(Self {
            w1: l1.weight.chunks(W).map(row).collect(),
            b1: row(&l1.bias),
            w2: std::array::from_fn(|k| row(&l2.weight[k * W..(k + 1) * W])),
            b2: row(&l2.bias),
            w3: row(&l3.weight),
            b3: l3.bias[0],
        })
    }

    #[inline]
    fn forward(&self, x: &[f32]) -> f32 {
        #[cfg(target_arch = "x86_64")]
        if crate::cpu::avx2_fma() {
            // SAFETY: the CPU has AVX2 and FMA (checked at run time, once).
            return unsafe { self.forward_avx2(x) };
        }
        self.forward_portable(x)
    }

    /// The same arithmetic compiled for AVX2 + FMA: 16 lanes are two registers instead of four.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(&self, x: &[f32]) -> f32 {
        self.forward_portable(x)
    }

    #[inline(always)]
    fn forward_portable(&self, x: &[f32]) -> f32 {
        // Each layer adds input k times row k of the weights: whole 16-lane rows at a time.
        let axpy = |acc: &mut [f32; W], a: f32, row: &[f32; W]| acc.iter_mut().zip(row).for_each(|(h, w)| *h += w * a);
        let mut h1 = self.b1;
        for (&xk, row) in x.iter().zip(&self.w1) {
            axpy(&mut h1, xk, row);
        }
        let mut h2 = self.b2;
        for (&a, row) in h1.iter().zip(&self.w2) {
            axpy(&mut h2, a.max(0.0), row);
        }
        let mut y = [0.0f32; W];
        y.iter_mut().zip(&h2).zip(&self.w3).for_each(|((y, h), w)| *y = h.max(0.0) * w);
        self.b3 + y.iter().sum::<f32>()
    }
}

impl Mlp {
    pub fn new(offset: &[f64], scale: &[f64], layers: Vec<Dense>) -> Result<Self, Error> {
        let first = layers.first().ok_or(Error::Model("an MLP needs at least one layer".into()))?;
        if offset.len() != first.inputs || scale.len() != first.inputs {
            return Err(Error::Model(format!(
                "{} inputs, but {} offsets and {} scales",
                first.inputs,
                offset.len(),
                scale.len()
            )));
        }
        if scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) || offset.iter().any(|o| !o.is_finite()) {
            return Err(Error::Model("input scales must be finite and positive, offsets finite".into()));
        }
        for pair in layers.windows(2) {
            if pair[0].outputs != pair[1].inputs {
                return Err(Error::Model(format!(
                    "a layer of {} outputs feeds one of {} inputs",
                    pair[0].outputs, pair[1].inputs
                )));
            }
        }
        if layers.last().is_some_and(|l| l.outputs != 1) {
            return Err(Error::Model("the last layer must have one output".into()));
        }
        Ok(Self {
            offset: offset.iter().map(|&o| o as f32).collect(),
            inv_scale: scale.iter().map(|&s| (1.0 / s) as f32).collect(),
            two_by_16: TwoBy16::of(&layers),
            layers,
        })
    }

    pub fn inputs(&self) -> usize {
        self.offset.len()
    }

    /// The single output for raw (unnormalised) inputs `x`.
    #[inline]
    pub fn forward(&self, x: &[f32]) -> f32 {
        let mut a = [0.0f32; MAX_WIDTH];
        let mut b = [0.0f32; MAX_WIDTH];
        for (k, ((&xk, &o), &s)) in x.iter().zip(&self.offset).zip(&self.inv_scale).enumerate() {
            a[k] = (xk - o) * s;
        }
        if let Some(f) = &self.two_by_16 {
            return f.forward(&a[..self.offset.len()]);
        }
        let last = self.layers.len() - 1;
        for (n, layer) in self.layers.iter().enumerate() {
            layer.apply(&a, &mut b, n < last);
            std::mem::swap(&mut a, &mut b);
        }
        a[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_matches_a_hand_computation() {
        // 2 inputs -> 2 hidden (ReLU) -> 1.
        let l1 = Dense::from_torch(&[vec![1.0, -1.0], vec![0.5, 2.0]], &[0.0, -1.0]).unwrap();
        let l2 = Dense::from_torch(&[vec![2.0, 3.0]], &[0.25]).unwrap();
        let mlp = Mlp::new(&[1.0, 0.0], &[2.0, 1.0], vec![l1, l2]).unwrap();
        // Normalised input: ((3 - 1) / 2, 1) = (1, 1); hidden: relu(0) = 0, relu(0.5 + 2 - 1) = 1.5.
        assert!((mlp.forward(&[3.0, 1.0]) - (0.25 + 3.0 * 1.5)).abs() < 1e-6);
    }

    #[test]
    fn the_16_wide_fast_path_equals_the_general_one() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        let mut layer = |o: usize, i: usize| {
            let w: Vec<Vec<f64>> = (0..o).map(|_| (0..i).map(|_| next()).collect()).collect();
            let b: Vec<f64> = (0..o).map(|_| next()).collect();
            Dense::from_torch(&w, &b).unwrap()
        };
        let layers = vec![layer(16, 11), layer(16, 16), layer(1, 16)];
        let fast = Mlp::new(&[0.1; 11], &[2.0; 11], layers.clone()).unwrap();
        let general = Mlp { two_by_16: None, ..fast.clone() };
        assert!(fast.two_by_16.is_some());
        for k in 0..50 {
            let x: Vec<f32> = (0..11).map(|i| ((k * 11 + i) as f32 * 0.37).sin() * 20.0).collect();
            assert!((fast.forward(&x) - general.forward(&x)).abs() < 1e-4);
        }
    }

    #[test]
    fn malformed_layers_are_refused_with_the_reason() {
        assert!(Dense::from_torch(&[vec![1.0, 2.0], vec![1.0]], &[0.0, 0.0])
            .unwrap_err()
            .to_string()
            .contains("ragged"));
        assert!(Dense::from_torch(&[vec![f64::NAN]], &[0.0]).unwrap_err().to_string().contains("non-finite"));
        let l = || Dense::from_torch(&[vec![1.0]], &[0.0]).unwrap();
        assert!(Mlp::new(&[0.0], &[0.0], vec![l()]).unwrap_err().to_string().contains("positive"));
        let wide = Dense::from_torch(&[vec![1.0], vec![1.0]], &[0.0, 0.0]).unwrap();
        assert!(Mlp::new(&[0.0], &[1.0], vec![wide]).unwrap_err().to_string().contains("one output"));
    }
}
