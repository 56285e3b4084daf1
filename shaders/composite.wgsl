// Compositing and camera effects on the GPU (`render/passes/composite.rs`): the same steps,
// in the same order and with the same tables, as the CPU path (`products/rgb.rs`,
// `products/camera_effects.rs`, `color.rs`), so that the two differ only where float
// arithmetic rounds differently.
//
//   layer   the objects' premultiplied linear RGBA, gain applied (an edge pixel whose centre
//           missed takes a covered neighbour's colour)                               -> A
//   motion  a box filter along the motion line, bilinear taps                    A -> B
//   blur_h, blur_v  separable Gaussian defocus, zero outside the layer     cur -> other -> cur
//   finish  per 4 pixels (3 words of packed RGB8): the background darkened by the shadow
//           catcher, the layer over it, the sensor noise
//
// A and B hold the layer rectangle (`p.rect`, cleared to 0 first); each dispatch covers one
// job rectangle (an object's, grown by the blurs' reach, or one the catcher shaded), so
// nothing is computed where no object or shadow can be. The output starts as a copy of the
// background.

struct Params {
    image: vec4<u32>,   // width, height, coverage source (0 resolve words, 1 texture, 2 colour alpha), flags
    rect: vec4<u32>,    // the layer: x0, y0, x1, y1 (exclusive)
    extra: vec4<u32>,   // coverage words per row, noise key, kernel radius, motion taps
    gain: vec4<f32>,    // linear gain per channel, noise σ (8-bit units)
    motion: vec4<f32>,  // image motion over the exposure (px), 0, 0
    kernel: array<vec4<f32>, 13>,   // defocus taps −r..=r, the centre at index r
    to_linear: array<vec4<f32>, 64>, // sRGB byte -> linear (`color::lut_to_linear`)
};

// Flags.
const SHADE: u32 = 1u;        // the catcher ran: darken by `shade`
const HOLDOUTS: u32 = 2u;     // holdout pixels (id 65535) are background
const EFFECTS: u32 = 4u;      // camera effects on (else the plain composite)
const IN_B: u32 = 8u;         // the finished layer is in B (motion ran)
const HOLDOUT_ID: u32 = 65535u;
const ENCODE_STEPS: f32 = 4096.0;

struct Job {
    rect: vec4<u32>, // x0, y0, x1, y1 of the dispatch's rectangle, image pixels
};

@group(0) @binding(0) var<storage, read> background: array<u32>;    // RGB8, packed
@group(0) @binding(1) var color: texture_2d<f32>;                    // sRGB colour, decoded on load
@group(0) @binding(2) var<storage, read> coverage_words: array<u32>; // the resolve's 8-bit words
@group(0) @binding(3) var coverage_tex: texture_2d<f32>;             // or the render pass's resolve
@group(0) @binding(4) var shade: texture_2d<f32>;
@group(0) @binding(5) var ids: texture_2d<u32>;
@group(0) @binding(6) var<storage, read> to_srgb: array<u32>;        // `color::encode_fast`'s table, 4 a word
@group(0) @binding(7) var<storage, read_write> layer_a: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> layer_b: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> rgb_out: array<u32>;  // RGB8, packed
@group(0) @binding(10) var<uniform> p: Params;
@group(1) @binding(0) var<uniform> job: Job;

fn flag(f: u32) -> bool {
    return (p.image.w & f) != 0u;
}

fn lin(v: u32) -> f32 {
    return p.to_linear[v / 4u][v % 4u];
}

// `color::encode_fast`: the table indexed by √linear.
fn encode_fast(l: f32) -> u32 {
    let s = sqrt(clamp(l, 0.0, 1.0));
    let i = u32(s * ENCODE_STEPS + 0.5);
    return (to_srgb[i / 4u] >> (8u * (i % 4u))) & 255u;
}

// `color::linear_to_srgb`: the exact transfer function (the plain composite's covered pixels).
fn encode_exact(l: f32) -> u32 {
    let c = clamp(l, 0.0, 1.0);
    var s: f32;
    if (c <= 0.0031308) {
        s = c * 12.92;
    } else {
        s = 1.055 * pow(c, 1.0 / 2.4) - 0.055;
    }
    return u32(s * 255.0 + 0.5);
}

fn covered_at(x: i32, y: i32) -> bool {
    let w = i32(p.image.x);
    let h = i32(p.image.y);
    if (x < 0 || y < 0 || x >= w || y >= h) {
        return false;
    }
    return textureLoad(color, vec2<i32>(x, y), 0).a == 1.0;
}

// The objects' share of pixel (x, y), 0–255.
fn coverage_of(x: u32, y: u32) -> u32 {
    if (flag(HOLDOUTS) && textureLoad(ids, vec2<u32>(x, y), 0).r == HOLDOUT_ID) {
        return 0u;
    }
    switch p.image.z {
        case 0u: {
            return (coverage_words[y * p.extra.x + x / 4u] >> (8u * (x % 4u))) & 255u;
        }
        case 1u: {
            return u32(round(textureLoad(coverage_tex, vec2<u32>(x, y), 0).r * 255.0));
        }
        default: {
            return u32(round(textureLoad(color, vec2<u32>(x, y), 0).a * 255.0));
        }
    }
}

fn layer_size() -> vec2<u32> {
    return vec2<u32>(p.rect.z - p.rect.x, p.rect.w - p.rect.y);
}

// The layer pixel (x, y within the layer rectangle) of invocation `gid` of a job; x = u32 max
// past the job's rectangle.
fn job_pixel(gid: vec3<u32>) -> vec2<u32> {
    let x = job.rect.x + gid.x;
    let y = job.rect.y + gid.y;
    if (x >= job.rect.z || y >= job.rect.w) {
        return vec2<u32>(0xffffffffu, 0u);
    }
    return vec2<u32>(x - p.rect.x, y - p.rect.y);
}

@compute @workgroup_size(8, 8, 1)
fn layer(@builtin(global_invocation_id) gid: vec3<u32>) {
    let at = job_pixel(gid);
    if (at.x == 0xffffffffu) {
        return;
    }
    let size = layer_size();
    let x = p.rect.x + at.x;
    let y = p.rect.y + at.y;
    var out = vec4<f32>(0.0);
    let a = coverage_of(x, y);
    if (a > 0u) {
        // `color::covered_neighbour`'s order.
        var offsets = array<vec2<i32>, 9>(
            vec2<i32>(0, 0), vec2<i32>(-1, 0), vec2<i32>(1, 0), vec2<i32>(0, -1), vec2<i32>(0, 1),
            vec2<i32>(-1, -1), vec2<i32>(1, -1), vec2<i32>(-1, 1), vec2<i32>(1, 1));
        for (var k = 0; k < 9; k++) {
            let q = vec2<i32>(i32(x), i32(y)) + offsets[k];
            if (covered_at(q.x, q.y)) {
                let alpha = f32(a) / 255.0;
                let c = textureLoad(color, q, 0).rgb;
                out = vec4<f32>(c * p.gain.xyz * alpha, alpha);
                break;
            }
        }
    }
    layer_a[at.y * size.x + at.x] = out;
}

fn tap_a(x: i32, y: i32) -> vec4<f32> {
    let size = vec2<i32>(layer_size());
    if (x < 0 || y < 0 || x >= size.x || y >= size.y) {
        return vec4<f32>(0.0);
    }
    return layer_a[u32(y) * u32(size.x) + u32(x)];
}

@compute @workgroup_size(8, 8, 1)
fn motion(@builtin(global_invocation_id) gid: vec3<u32>) {
    let at = job_pixel(gid);
    if (at.x == 0xffffffffu) {
        return;
    }
    let size = layer_size();
    let taps = p.extra.w;
    let m = p.motion.xy;
    var acc = vec4<f32>(0.0);
    for (var t = 0u; t < taps; t++) {
        let s = f32(t) / f32(taps - 1u) - 0.5;
        let q = vec2<f32>(f32(at.x), f32(at.y)) + s * m;
        let f = floor(q);
        let d = q - f;
        let i = vec2<i32>(f);
        var sample = vec4<f32>(0.0);
        sample += tap_a(i.x, i.y) * ((1.0 - d.x) * (1.0 - d.y));
        sample += tap_a(i.x + 1, i.y) * (d.x * (1.0 - d.y));
        sample += tap_a(i.x, i.y + 1) * ((1.0 - d.x) * d.y);
        sample += tap_a(i.x + 1, i.y + 1) * (d.x * d.y);
        acc += sample;
    }
    layer_b[at.y * size.x + at.x] = acc / f32(taps);
}

fn kernel_tap(j: i32) -> f32 {
    let k = u32(j + i32(p.extra.z));
    return p.kernel[k / 4u][k % 4u];
}

// One direction of the defocus, from the current layer to the other (`forward`) or back.
fn blur(gid: vec3<u32>, step: vec2<i32>, forward: bool) {
    let pixel = job_pixel(gid);
    if (pixel.x == 0xffffffffu) {
        return;
    }
    let size = vec2<i32>(layer_size());
    let r = i32(p.extra.z);
    let at = vec2<i32>(pixel);
    let along = dot(at, step);
    let len = dot(size, step);
    let from_b = flag(IN_B) == forward;
    var acc = vec4<f32>(0.0);
    for (var j = max(along - r, 0); j < min(along + r + 1, len); j++) {
        let q = at + (j - along) * step;
        let i = u32(q.y * size.x + q.x);
        var s: vec4<f32>;
        if (from_b) {
            s = layer_b[i];
        } else {
            s = layer_a[i];
        }
        acc += kernel_tap(j - along) * s;
    }
    let i = pixel.y * u32(size.x) + pixel.x;
    if (from_b) {
        layer_a[i] = acc;
    } else {
        layer_b[i] = acc;
    }
}

@compute @workgroup_size(8, 8, 1)
fn blur_h(@builtin(global_invocation_id) gid: vec3<u32>) {
    blur(gid, vec2<i32>(1, 0), true);
}

@compute @workgroup_size(8, 8, 1)
fn blur_v(@builtin(global_invocation_id) gid: vec3<u32>) {
    blur(gid, vec2<i32>(0, 1), false);
}

// `rng::pixel_hash` (Wellons' lowbias32).
fn hash(v: u32) -> u32 {
    var x = v;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

// `rng::pixel_normal`: a standard normal draw for sample `n` of the frame's noise, Box–Muller
// over two hashed uniforms: samples 2k and 2k + 1 are the cosine and sine of pair k.
fn pixel_normal(n: u32) -> f32 {
    let key = p.extra.y;
    let k = n / 2u;
    let u1 = (f32(hash(key ^ hash(2u * k)) >> 8u) + 0.5) / 16777216.0;
    let u2 = f32(hash(key ^ hash(2u * k + 1u)) >> 8u) / 16777216.0;
    let r = sqrt(-2.0 * log(u1));
    // The angle in [−π, π), where WGSL specifies sin and cos.
    let angle = 6.2831855 * u2 - 3.1415927;
    if ((n & 1u) == 0u) {
        return r * cos(angle);
    }
    return r * sin(angle);
}

fn byte_of(word: u32, k: u32) -> u32 {
    return (word >> (8u * k)) & 255u;
}

// The final bytes of pixel `px` (its index in the frame), background bytes `bg`.
fn finished(px: u32, bg: vec3<u32>) -> vec3<u32> {
    let x = px % p.image.x;
    let y = px / p.image.x;
    var rgb = bg;
    let holdout = flag(HOLDOUTS) && textureLoad(ids, vec2<u32>(x, y), 0).r == HOLDOUT_ID;
    if (flag(SHADE) && !holdout) {
        let s = u32(round(textureLoad(shade, vec2<u32>(x, y), 0).r * 255.0));
        if (s < 255u) {
            let f = f32(s) / 255.0;
            rgb = vec3<u32>(encode_fast(lin(bg.x) * f), encode_fast(lin(bg.y) * f), encode_fast(lin(bg.z) * f));
        }
    }
    if (x < p.rect.x || y < p.rect.y || x >= p.rect.z || y >= p.rect.w) {
        return rgb;
    }
    let size = layer_size();
    let li = (y - p.rect.y) * size.x + (x - p.rect.x);
    var l: vec4<f32>;
    if (flag(IN_B)) {
        l = layer_b[li];
    } else {
        l = layer_a[li];
    }
    if (l.a <= 1.0 / 512.0) {
        return rgb;
    }
    let a = min(l.a, 1.0);
    if (!flag(EFFECTS) && a == 1.0) {
        return vec3<u32>(encode_exact(l.r), encode_exact(l.g), encode_exact(l.b));
    }
    var out: vec3<u32>;
    for (var c = 0u; c < 3u; c++) {
        let blended = l[c] + (1.0 - a) * lin(rgb[c]);
        var v = f32(encode_fast(blended));
        if (p.gain.w > 0.0) {
            v += a * p.gain.w * pixel_normal(px * 3u + c);
        }
        // Halves away from zero, as Rust's `round` (WGSL's rounds them to even).
        out[c] = u32(clamp(floor(v + 0.5), 0.0, 255.0));
    }
    return out;
}

@compute @workgroup_size(64, 1, 1)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let w = p.image.x;
    let y = job.rect.y + gid.y;
    if (y >= job.rect.w) {
        return;
    }
    let first = (y * w + job.rect.x) / 4u;
    let g = first + gid.x;
    let end = y * w + job.rect.z;
    if (4u * g >= end) {
        return;
    }
    let total = w * p.image.y;
    var bytes: array<u32, 12>;
    for (var k = 0u; k < 3u; k++) {
        let word = background[3u * g + k];
        for (var b = 0u; b < 4u; b++) {
            bytes[4u * k + b] = byte_of(word, b);
        }
    }
    for (var i = 0u; i < 4u; i++) {
        let px = 4u * g + i;
        if (px < total) {
            let rgb = finished(px, vec3<u32>(bytes[3u * i], bytes[3u * i + 1u], bytes[3u * i + 2u]));
            bytes[3u * i] = rgb.x;
            bytes[3u * i + 1u] = rgb.y;
            bytes[3u * i + 2u] = rgb.z;
        }
    }
    for (var k = 0u; k < 3u; k++) {
        rgb_out[3u * g + k] = bytes[4u * k] | (bytes[4u * k + 1u] << 8u) | (bytes[4u * k + 2u] << 16u) | (bytes[4u * k + 3u] << 24u);
    }
}
