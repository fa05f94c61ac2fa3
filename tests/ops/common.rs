//! Helpers shared by the op tests: seeded inputs, finite differences, comparisons.

use gastereo_core::{SeededRng, Tensor};

/// Central finite differences of `L(inputs) = Σ forward(inputs) · probe` in f64, compared with the
/// analytic gradients `backward(inputs, probe)`. Checks up to `max_probes` elements per input
/// (all of them for tiny inputs) and returns the largest error relative to max(1, |numerical|).
pub fn gradcheck(
    name: &str,
    inputs: &[Tensor<f64>],
    forward: impl Fn(&[Tensor<f64>]) -> Tensor<f64>,
    backward: impl Fn(&[Tensor<f64>], &Tensor<f64>) -> Vec<Tensor<f64>>,
    tol: f64,
) -> f64 {
    let out = forward(inputs);
    let probe = SeededRng::new(99).uniform(out.shape(), -1.0, 1.0).to_f64();
    let analytic = backward(inputs, &probe);
    assert_eq!(analytic.len(), inputs.len(), "{name}: one gradient per input");
    let loss = |xs: &[Tensor<f64>]| -> f64 { forward(xs).data().iter().zip(probe.data()).map(|(a, b)| a * b).sum() };
    let h = 1e-6;
    let max_probes = 300;
    let mut worst: f64 = 0.0;
    for (which, x) in inputs.iter().enumerate() {
        assert_eq!(analytic[which].shape(), x.shape(), "{name}: gradient {which} shape");
        let stride = (x.numel() / max_probes).max(1);
        for i in (0..x.numel()).step_by(stride) {
            let mut xs = inputs.to_vec();
            xs[which].data_mut()[i] = x.data()[i] + h;
            let up = loss(&xs);
            xs[which].data_mut()[i] = x.data()[i] - h;
            let down = loss(&xs);
            let numerical = (up - down) / (2.0 * h);
            let err = (analytic[which].data()[i] - numerical).abs() / numerical.abs().max(1.0);
            assert!(
                err <= tol,
                "{name}: d/dinput{which}[{i}] analytic {} vs numerical {numerical} (error {err:e} > {tol:e})",
                analytic[which].data()[i]
            );
            worst = worst.max(err);
        }
    }
    println!("GRADCHECK {name}: max relative error {worst:.3e} (tolerance {tol:e})");
    worst
}

/// Seeded uniform f64 tensor.
pub fn uniform(seed: u64, shape: &[usize], lo: f32, hi: f32) -> Tensor<f64> {
    SeededRng::new(seed).uniform(shape, lo, hi).to_f64()
}

use gastereo_core::ConvParams;
use gastereo_gpu::{Gpu, GpuOptions, GpuTensor};
use std::sync::{Mutex, OnceLock};

/// Storage-binding limit of the second device: every test tensor above 2 KiB is split.
pub const TINY_BINDING: u64 = 2 << 10;

/// The GPU cross-checks run twice: on the device as it is, and with bindings limited to
/// [`TINY_BINDING`] so that the same inputs take the split paths for big tensors.
pub fn gpus() -> [&'static Gpu; 2] {
    gpus_binding(TINY_BINDING)
}

/// As [`gpus`], with another limit for the second device (LGA needs 75 filter planes × 5 rows).
pub fn gpus_binding(tiny: u64) -> [&'static Gpu; 2] {
    static OPEN: Mutex<Vec<(Option<u64>, &'static Gpu)>> = Mutex::new(Vec::new());
    let get = |max: Option<u64>| {
        let mut open = OPEN.lock().unwrap();
        if let Some(&(_, g)) = open.iter().find(|(m, _)| *m == max) {
            return g;
        }
        gastereo_gpu::runtime::validation::watch();
        let gpu = Gpu::new(&GpuOptions { max_binding_bytes: max, ..GpuOptions::default() })
            .expect("a GPU adapter (lavapipe)");
        let gpu: &'static Gpu = Box::leak(Box::new(gpu));
        open.push((max, gpu));
        gpu
    };
    [get(None), get(Some(tiny))]
}

/// Asserts `|gpu − reference| ≤ atol + rtol·|reference|` everywhere and reports the largest absolute error.
pub fn assert_close(name: &str, gpu: &Gpu, got: &Tensor<f32>, want: &Tensor<f32>, atol: f32, rtol: f32) -> f32 {
    let on = format!("{} (binding {} B)", gpu.name(), gpu.max_binding_bytes());
    let messages = gastereo_gpu::runtime::validation::take();
    assert!(messages.is_empty(), "{name} on {on}: the validation layer reported\n{}", messages.join("\n"));
    assert_close_on("GPUCHECK", name, &on, got, want, atol, rtol)
}

/// As [`assert_close`], for the native CPU backend (see [`on_cpu`]).
pub fn assert_close_cpu(name: &str, got: &Tensor<f32>, want: &Tensor<f32>, atol: f32, rtol: f32) -> f32 {
    assert_close_on("CPUCHECK", name, "the native CPU backend", got, want, atol, rtol)
}

fn assert_close_on(
    tag: &str,
    name: &str,
    on: &str,
    got: &Tensor<f32>,
    want: &Tensor<f32>,
    atol: f32,
    rtol: f32,
) -> f32 {
    assert_eq!(got.shape(), want.shape(), "{name}: shape");
    let mut worst = 0.0f32;
    for (i, (&g, &w)) in got.data().iter().zip(want.data()).enumerate() {
        let err = (g - w).abs();
        assert!(err <= atol + rtol * w.abs(), "{name} on {on}: element {i} is {g}, the reference says {w}");
        worst = worst.max(err);
    }
    println!("{tag} {name}: max abs error {worst:.3e} (atol {atol:e}, rtol {rtol:e}; {} elements; {on})", want.numel());
    worst
}

/// Runs `f` on the native CPU backend with 1, 2 and 3 threads, asserts that the three results are
/// bit-identical, and returns them.
pub fn on_cpu<R: PartialEq + std::fmt::Debug + Send>(name: &str, f: impl Fn() -> R + Sync) -> R {
    let runs: Vec<R> = [1, 2, 3].map(|threads| gastereo_cpu::Cpu::new(threads).install(&f)).into();
    for (threads, r) in [2, 3].iter().zip(&runs[1..]) {
        assert!(*r == runs[0], "{name}: {threads} threads give another result than 1 thread");
    }
    runs.into_iter().next().unwrap()
}

/// Seeded uniform f32 tensor.
pub fn uniform32(seed: u64, shape: &[usize], lo: f32, hi: f32) -> Tensor<f32> {
    SeededRng::new(seed).uniform(shape, lo, hi)
}

/// One case of `tests/fixtures/torch_ops.safetensors` (written by `gen_torch_fixtures.py`).
pub struct TorchCase {
    pub name: String,
    params: std::collections::HashMap<String, String>,
    tensors: std::collections::HashMap<String, Tensor<f64>>,
}

impl TorchCase {
    pub fn get(&self, key: &str) -> &Tensor<f64> {
        self.tensors.get(key).unwrap_or_else(|| panic!("fixture {} has no tensor {key}", self.name))
    }

    pub fn param(&self, key: &str) -> usize {
        self.params[key].parse().unwrap_or_else(|_| panic!("fixture {}: parameter {key}", self.name))
    }

    pub fn size(&self) -> Vec<usize> {
        self.params["size"].split('x').map(|v| v.parse().unwrap()).collect()
    }
}

/// The fixture cases of one op, in name order; the file must hold at least one.
pub fn torch_cases(op: &str) -> Vec<TorchCase> {
    use safetensors::SafeTensors;
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    let bytes = BYTES.get_or_init(|| {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/torch_ops.safetensors");
        std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"))
    });
    let (_, header) = SafeTensors::read_metadata(bytes).expect("fixture header");
    let st = SafeTensors::deserialize(bytes).expect("fixture tensors");
    let meta = header.metadata().clone().unwrap_or_default();
    let mut names: Vec<&String> = meta.keys().collect();
    names.sort();
    let mut cases = Vec::new();
    for name in names {
        let mut fields = meta[name].split(';');
        if fields.next() != Some(op) {
            continue;
        }
        let params = fields.filter_map(|f| f.split_once('=')).map(|(k, v)| (k.to_string(), v.to_string())).collect();
        let mut tensors = std::collections::HashMap::new();
        for full in st.names() {
            if let Some(key) = full.strip_prefix(&format!("{name}/")) {
                let view = st.tensor(full).unwrap();
                assert_eq!(view.dtype(), safetensors::Dtype::F64, "{full}");
                let data: Vec<f64> = bytemuck_f64(view.data());
                tensors.insert(key.to_string(), Tensor::from_vec(view.shape(), data));
            }
        }
        cases.push(TorchCase { name: name.clone(), params, tensors });
    }
    assert!(!cases.is_empty(), "no PyTorch fixture for {op}");
    cases
}

fn bytemuck_f64(bytes: &[u8]) -> Vec<f64> {
    bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect()
}

/// Asserts two f64 tensors agree within `atol + rtol·|want|` and reports the largest error.
pub fn assert_close64(name: &str, got: &Tensor<f64>, want: &Tensor<f64>, atol: f64, rtol: f64) -> f64 {
    assert_eq!(got.shape(), want.shape(), "{name}: shape");
    let mut worst = 0.0f64;
    for (i, (&g, &w)) in got.data().iter().zip(want.data()).enumerate() {
        let err = (g - w).abs();
        assert!(err <= atol + rtol * w.abs(), "{name}: element {i} is {g}, PyTorch says {w}");
        worst = worst.max(err);
    }
    println!("TORCHCHECK {name}: max abs error {worst:.3e} (atol {atol:e}, rtol {rtol:e})");
    worst
}

type Fwd<T> = fn(&Tensor<T>, &Tensor<T>, ConvParams) -> gastereo_core::Result<Tensor<T>>;
type Bwd<T> = fn(&Tensor<T>, &Tensor<T>, &Tensor<T>, ConvParams) -> gastereo_core::Result<(Tensor<T>, Tensor<T>)>;
type GpuFwd = fn(&Gpu, &GpuTensor, &GpuTensor, ConvParams) -> gastereo_core::Result<GpuTensor>;
type GpuBwd = fn(&Gpu, &GpuTensor, &GpuTensor, &GpuTensor, ConvParams) -> gastereo_core::Result<(GpuTensor, GpuTensor)>;

/// A seeded problem of a convolution-like op: name, input and weight shapes, parameters, seed.
pub type ConvCase = (&'static str, &'static [usize], &'static [usize], ConvParams, u64);

/// A convolution-like op (conv, conv_transpose) on both backends, in both precisions, so that its
/// three kinds of checks are written once.
pub struct ConvFamily {
    pub fwd32: Fwd<f32>,
    pub bwd32: Bwd<f32>,
    pub fwd64: Fwd<f64>,
    pub bwd64: Bwd<f64>,
    pub gpu_fwd: GpuFwd,
    pub gpu_bwd: GpuBwd,
    pub cpu_fwd: Fwd<f32>,
    pub cpu_bwd: Bwd<f32>,
}

impl ConvFamily {
    /// The reference's input and weight gradients against central finite differences.
    pub fn gradcheck(&self, name: &str, x: &[usize], w: &[usize], p: ConvParams) {
        let inputs = [uniform(1, x, -1.0, 1.0), uniform(2, w, -1.0, 1.0)];
        gradcheck(
            name,
            &inputs,
            |t| (self.fwd64)(&t[0], &t[1], p).unwrap(),
            |t, g| {
                let (gx, gw) = (self.bwd64)(&t[0], &t[1], g, p).unwrap();
                vec![gx, gw]
            },
            1e-7,
        );
    }

    /// Seeded inputs, output gradient and the reference's forward and gradients in f32.
    fn problem(&self, x: &[usize], w: &[usize], p: ConvParams, seed: u64) -> [Tensor<f32>; 6] {
        let (xh, wh) = (uniform32(seed, x, -1.0, 1.0), uniform32(seed + 1, w, -1.0, 1.0));
        let y = (self.fwd32)(&xh, &wh, p).unwrap();
        let gy = uniform32(seed + 2, y.shape(), -1.0, 1.0);
        let (gx, gw) = (self.bwd32)(&xh, &wh, &gy, p).unwrap();
        [xh, wh, gy, y, gx, gw]
    }

    /// Forward and both gradients on the native CPU backend (1, 2 and 3 threads, bit-identical)
    /// against the reference in f32, with the GPU's tolerance.
    pub fn cpu_check(&self, cases: &[ConvCase]) {
        for &(name, x, w, p, seed) in cases {
            let [xh, wh, gy, y, gx, gw] = self.problem(x, w, p, seed);
            let got = on_cpu(name, || (self.cpu_fwd)(&xh, &wh, p).unwrap());
            assert_close_cpu(&format!("{name} forward"), &got, &y, 1e-4, 1e-4);
            let (gxc, gwc) = on_cpu(name, || (self.cpu_bwd)(&xh, &wh, &gy, p).unwrap());
            assert_close_cpu(&format!("{name} input grad"), &gxc, &gx, 1e-4, 1e-4);
            assert_close_cpu(&format!("{name} weight grad"), &gwc, &gw, 1e-4, 1e-4);
        }
    }

    /// Forward and both gradients on the GPU against the reference in f32. Tolerance 1e-4 absolute
    /// + 1e-4 relative, for sums of up to a few hundred products in another order.
    pub fn gpu_check(&self, cases: &[ConvCase]) {
        for &(name, x, w, p, seed) in cases {
            self.gpu_check_one(name, x, w, p, seed);
        }
    }

    fn gpu_check_one(&self, name: &str, x: &[usize], w: &[usize], p: ConvParams, seed: u64) {
        let [xh, wh, gy, y, gx, gw] = self.problem(x, w, p, seed);
        for gpu in gpus() {
            let (xd, wd, gyd) = (gpu.upload(&xh).unwrap(), gpu.upload(&wh).unwrap(), gpu.upload(&gy).unwrap());
            let yd = (self.gpu_fwd)(gpu, &xd, &wd, p).unwrap();
            assert_close(&format!("{name} forward"), gpu, &gpu.download(&yd).unwrap(), &y, 1e-4, 1e-4);
            let (gxd, gwd) = (self.gpu_bwd)(gpu, &xd, &wd, &gyd, p).unwrap();
            assert_close(&format!("{name} input grad"), gpu, &gpu.download(&gxd).unwrap(), &gx, 1e-4, 1e-4);
            assert_close(&format!("{name} weight grad"), gpu, &gpu.download(&gwd).unwrap(), &gw, 1e-4, 1e-4);
        }
    }

    /// The reference against the PyTorch fixtures of `op`.
    pub fn torch_check(&self, op: &str) {
        for case in torch_cases(op) {
            let (x, w) = (case.get("x"), case.get("w"));
            let (stride, padding) = (case.param("stride"), case.param("padding"));
            let p = if x.shape().len() == 4 {
                ConvParams::conv2d(stride, padding)
            } else {
                ConvParams::conv3d(stride, padding)
            };
            let y = (self.fwd64)(x, w, p).unwrap();
            assert_close64(&format!("{} forward", case.name), &y, case.get("out"), 1e-12, 1e-12);
            let (gx, gw) = (self.bwd64)(x, w, case.get("grad_out"), p).unwrap();
            assert_close64(&format!("{} input grad", case.name), &gx, case.get("grad_x"), 1e-12, 1e-12);
            assert_close64(&format!("{} weight grad", case.name), &gw, case.get("grad_w"), 1e-12, 1e-12);
        }
    }
}
