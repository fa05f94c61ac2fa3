//! The runtime on whatever adapter is here (lavapipe in CI): errors instead of panics, buffer reuse,
//! timestamps and adapter choice.

use gastereo_core::{SeededRng, Tensor};
use gastereo_gpu::{Gpu, GpuOptions};

fn gpu() -> Gpu {
    Gpu::new(&GpuOptions::default()).expect("a GPU adapter (lavapipe)")
}

#[test]
fn runtime_tensor_beyond_the_largest_buffer_is_an_error_naming_its_shape() {
    let gpu = gpu();
    let shape = [1 << 20, 1 << 12];
    let err = gpu.empty(&shape).err().expect("16 GiB cannot be one buffer").to_string();
    assert!(err.contains("[1048576, 4096]") && err.contains("largest buffer"), "{err}");
}

#[test]
fn runtime_window_beyond_the_binding_limit_is_an_error() {
    let gpu = Gpu::new(&GpuOptions { max_binding_bytes: Some(4096), ..Default::default() }).unwrap();
    let t = gpu.zeros(&[4, 1000]).unwrap();
    let err = t.window(&gpu, 0, 4000).err().expect("16000 bytes > 4096").to_string();
    assert!(err.contains("4096-byte binding limit"), "{err}");
    // A window starts at a multiple of the adapter's storage offset alignment, larger on
    // SwiftShader than on lavapipe: one from element 1000 starts before byte 4000 there and holds
    // more than 4096 bytes. One from byte 4096 fits under any alignment up to 4096.
    assert!(t.window(&gpu, 1024, 1000).is_ok());
}

#[test]
fn runtime_round_trip_and_buffer_reuse() {
    let gpu = gpu();
    let host = SeededRng::new(5).uniform(&[3, 7, 11], -1.0, 1.0);
    for _ in 0..3 {
        let t = gpu.upload(&host).unwrap();
        assert_eq!(gpu.download(&t).unwrap(), host);
    }
    // Each round trip returned its buffer, so the pool never held more than one tensor of this size.
    assert!(gpu.peak_bytes() < 2 * 3 * 7 * 11 * 4, "peak {}", gpu.peak_bytes());
    let z = gpu.zeros(&[5, 5]).unwrap();
    assert_eq!(gpu.download(&z).unwrap(), Tensor::zeros(&[5, 5]));
}

#[test]
fn runtime_timestamps_measure_the_recorded_kernels() {
    let gpu = gpu();
    if !gpu.start_timing() {
        eprintln!("{} has no timestamp queries", gpu.name());
        return;
    }
    let x = gpu.upload(&SeededRng::new(6).uniform(&[64, 1024], -1.0, 1.0)).unwrap();
    let y = gastereo_gpu::elementwise::relu(&gpu, &x).unwrap();
    let times = gpu.stop_timing().unwrap();
    assert_eq!(times.passes, 1);
    assert!(times.seconds > 0.0 && times.seconds < 10.0, "{}", times.seconds);
    assert_eq!(times.by_kernel.len(), 1);
    let (kernel, seconds, passes) = &times.by_kernel[0];
    assert_eq!((kernel.as_str(), *seconds, *passes), ("elementwise::relu", times.seconds, 1));
    drop(y);
}

#[test]
fn runtime_unknown_adapter_is_an_error_listing_the_adapters() {
    let err = Gpu::new(&GpuOptions { adapter: Some("no-such-gpu".into()), ..Default::default() }).err().unwrap();
    let msg = err.to_string();
    assert!(msg.contains("no-such-gpu") && msg.contains("found"), "{msg}");
}

/// A data-parallel run's ranks on a node take the adapters of the most preferred kind in turn,
/// the index wrapping around their number (where there is one, every index opens it).
#[test]
fn runtime_adapter_index_wraps_around_the_adapters_of_the_preferred_kind() {
    let preferred = gpu().info().device_type;
    let of_kind: Vec<String> =
        gastereo_gpu::adapters().into_iter().filter(|a| a.device_type == preferred).map(|a| a.name).collect();
    let names: Vec<String> = (0..of_kind.len() + 2)
        .map(|index| Gpu::new(&GpuOptions { index: Some(index), ..Default::default() }).unwrap().name().to_string())
        .collect();
    for (index, name) in names.iter().enumerate() {
        assert_eq!(name, &names[index % of_kind.len()], "index {index}");
        assert!(of_kind.contains(name), "{name} is not among {of_kind:?}");
    }
}

/// Threads sharing one device record into its one encoder and reuse each other's freed buffers:
/// work must still run in the order it was recorded (a submission racing a later one did not).
#[test]
fn runtime_threads_sharing_a_device_get_their_own_results() {
    let gpu = gpu();
    std::thread::scope(|s| {
        for seed in 0..4 {
            let gpu = &gpu;
            s.spawn(move || {
                for round in 0..40 {
                    let x = SeededRng::new(seed * 100 + round).uniform(&[3, 1000], -1.0, 1.0);
                    let want: Vec<f32> = x.data().iter().map(|v| v.max(0.0)).collect();
                    let y = gastereo_gpu::elementwise::relu(gpu, &gpu.upload(&x).unwrap()).unwrap();
                    assert_eq!(gpu.download(&y).unwrap().data(), &want[..], "thread {seed}, round {round}");
                }
            });
        }
    });
}
