//! Weight exchange: parameters as PyTorch-named tensors (`NamedTensor`), a weights file read
//! by name (`WeightMap`), the deterministic writer, and the `Named` trait through which every
//! network exports and imports its parameters with PyTorch's names and layouts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::{Param, ParamId};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use pgvl_data::{SafetensorsFile, TensorRef, write_safetensors};

use crate::{LearnError, Result};

/// One named parameter tensor, in PyTorch's layout.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    /// PyTorch-style name, e.g. `encoder.convs.0.weight`.
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub values: Vec<f32>,
}

impl NamedTensor {
    /// A named tensor.
    pub fn new(name: String, shape: Vec<usize>, values: Vec<f32>) -> Self {
        Self { name, shape, values }
    }
}

/// A weights file read into memory, by name.
#[derive(Debug, Clone)]
pub struct WeightMap {
    path: PathBuf,
    tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

impl WeightMap {
    /// Reads a safetensors weights file.
    pub fn read(path: &Path) -> Result<Self> {
        let file = SafetensorsFile::open(path)?;
        let mut tensors = BTreeMap::new();
        for info in file.tensors() {
            let (shape, v) = file.f32(&info.name)?;
            tensors.insert(info.name.clone(), (shape, v));
        }
        Ok(Self { path: path.to_path_buf(), tensors })
    }

    /// Builds a map from exported tensors (no file).
    pub fn from_tensors(tensors: Vec<NamedTensor>) -> Self {
        Self {
            path: PathBuf::from("<memory>"),
            tensors: tensors.into_iter().map(|t| (t.name, (t.shape, t.values))).collect(),
        }
    }

    /// The tensor `name` with exactly `shape`, or an error naming both.
    pub(crate) fn take(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        match self.tensors.get(name) {
            Some((s, v)) if s == shape => Ok(v.clone()),
            other => Err(LearnError::ShapeMismatch {
                path: self.path.clone(),
                name: name.into(),
                expected: shape.to_vec(),
                found: other.map(|(s, _)| s.clone()).unwrap_or_default(),
            }),
        }
    }

    /// The number of values in all tensors together.
    pub fn total_values(&self) -> u128 {
        self.tensors.values().map(|(_, v)| v.len() as u128).sum()
    }

    /// Tensor names, sorted.
    pub fn names(&self) -> Vec<&str> {
        self.tensors.keys().map(String::as_str).collect()
    }

    /// The values of tensor `name`, if present.
    pub fn get(&self, name: &str) -> Option<&[f32]> {
        self.tensors.get(name).map(|(_, v)| v.as_slice())
    }
}

/// Writes `tensors` as a safetensors file (atomically) with `metadata`.
pub(crate) fn write_weights(
    path: &Path,
    tensors: &[NamedTensor],
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let refs: Vec<(&str, Vec<usize>, TensorRef<'_>)> =
        tensors.iter().map(|t| (t.name.as_str(), t.shape.clone(), TensorRef::F32(&t.values))).collect();
    Ok(write_safetensors(path, &refs, metadata)?)
}

pub(crate) fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() { name.to_string() } else { format!("{prefix}.{name}") }
}

pub(crate) fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32 tensor data")
}

/// A parameter whose id is a hash of its name, so that optimiser state saved by one process
/// (keyed by parameter id) finds its parameters again in another (`--resume`).
pub(crate) fn param<const D: usize>(name: &str, t: Tensor<D>) -> Param<Tensor<D>> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325; // FNV-1a
    for b in name.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    let t = if t.is_autodiff() { t.set_require_grad(true) } else { t };
    Param::initialized(ParamId::from(h), t)
}

pub(crate) fn put_linear(out: &mut Vec<NamedTensor>, name: &str, l: &Linear) {
    // burn stores [d_in, d_out]; PyTorch's nn.Linear stores [d_out, d_in].
    let w = l.weight.val().transpose();
    out.push(NamedTensor::new(join(name, "weight"), w.dims().to_vec(), values(w)));
    if let Some(b) = &l.bias {
        out.push(NamedTensor::new(join(name, "bias"), b.val().dims().to_vec(), values(b.val())));
    }
}

pub(crate) fn take_linear(src: &WeightMap, name: &str, l: &mut Linear, device: &Device) -> Result<()> {
    let [d_in, d_out] = l.weight.val().dims();
    let w = src.take(&join(name, "weight"), &[d_out, d_in])?;
    let w = Tensor::<2>::from_data(TensorData::new(w, [d_out, d_in]), device).transpose();
    l.weight = param(&join(name, "weight"), w);
    let b = src.take(&join(name, "bias"), &[d_out])?;
    l.bias = Some(param(&join(name, "bias"), Tensor::from_data(TensorData::new(b, [d_out]), device)));
    Ok(())
}

pub(crate) fn put_conv<const D: usize>(
    out: &mut Vec<NamedTensor>,
    name: &str,
    w: &Param<Tensor<D>>,
    b: &Option<Param<Tensor<1>>>,
) {
    // Conv2d [out, in, k, k] and ConvTranspose2d [in, out, k, k] match PyTorch already.
    out.push(NamedTensor::new(join(name, "weight"), w.val().dims().to_vec(), values(w.val())));
    if let Some(b) = b {
        out.push(NamedTensor::new(join(name, "bias"), b.val().dims().to_vec(), values(b.val())));
    }
}

pub(crate) fn take_conv(
    src: &WeightMap,
    name: &str,
    w: &mut Param<Tensor<4>>,
    b: &mut Option<Param<Tensor<1>>>,
    device: &Device,
) -> Result<()> {
    let dims = w.val().dims();
    let wv = src.take(&join(name, "weight"), &dims)?;
    *w = param(&join(name, "weight"), Tensor::from_data(TensorData::new(wv, dims), device));
    let n = b.as_ref().map(|b| b.val().dims()[0]).unwrap_or(0);
    let bv = src.take(&join(name, "bias"), &[n])?;
    *b = Some(param(&join(name, "bias"), Tensor::from_data(TensorData::new(bv, [n]), device)));
    Ok(())
}

/// A network whose parameters can be written as, and read from, PyTorch-style named tensors.
pub(crate) trait Named {
    /// Appends every parameter under `prefix`.
    fn export(&self, prefix: &str, out: &mut Vec<NamedTensor>);
    /// Replaces every parameter with the tensor of the same name in `src`.
    fn import(&mut self, prefix: &str, src: &WeightMap, device: &Device) -> Result<()>;
}
