// C = A·B for row-major A (M×K), B (K×N), C (M×N), M and N multiples of 8, each in one binding:
// the matmul ceiling of `gastereo bench`. Each invocation keeps an 8×8 block of C in registers
// and reads B as vec4s; neighbouring invocations take neighbouring blocks of columns and share A.
// No workgroup memory: lavapipe serves it 5–15× slower than storage reads.

struct Mm {
    m: u32, n: u32, k: u32,
}

@group(0) @binding(0) var<uniform> p: Mm;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> c: array<vec4<f32>>;

@compute @workgroup_size(16, 4)
fn matmul(@builtin(global_invocation_id) gid: vec3<u32>) {
    let col4 = gid.x * 2u;
    let row0 = gid.y * 8u;
    let n4 = p.n / 4u;
    if col4 >= n4 || row0 >= p.m { return; }
    var acc: array<vec4<f32>, 16>;
    for (var kk = 0u; kk < p.k; kk++) {
        let b0 = b[kk * n4 + col4];
        let b1 = b[kk * n4 + col4 + 1u];
        for (var r = 0u; r < 8u; r++) {
            let av = a[(row0 + r) * p.k + kk];
            acc[2u * r] += av * b0;
            acc[2u * r + 1u] += av * b1;
        }
    }
    for (var r = 0u; r < 8u; r++) {
        c[(row0 + r) * n4 + col4] = acc[2u * r];
        c[(row0 + r) * n4 + col4 + 1u] = acc[2u * r + 1u];
    }
}
