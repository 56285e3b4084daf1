// The MSAA coverage resolved only where objects can be: their screen rectangles, widened to
// whole 4-pixel words and made disjoint, one job (rectangle) per dispatch. Each pixel's
// covered share of its 4 samples as 8-bit unorm, 4 pixels a word, the value a render-pass
// resolve gives (the mean of the samples, rounded to the nearest step); the words outside the
// rectangles stay as cleared (0: no object reaches them).

struct Job {
    rect: vec4<u32>,  // x0, y0, x1, y1 (x0 and x1 multiples of 4)
    image: vec4<u32>, // width, words per row
};

@group(0) @binding(0) var samples: texture_multisampled_2d<f32>;
@group(0) @binding(1) var<storage, read_write> words: array<u32>;
@group(0) @binding(2) var<uniform> job: Job;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x0 = job.rect.x + gid.x * 4u;
    let y = job.rect.y + gid.y;
    if (x0 >= job.rect.z || y >= job.rect.w) {
        return;
    }
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let x = x0 + k;
        if (x < job.image.x) {
            var covered = 0.0;
            for (var s = 0; s < 4; s++) {
                covered += textureLoad(samples, vec2<i32>(i32(x), i32(y)), s).r;
            }
            // 0–4 samples: 0, 63.75, 127.5, 191.25, 255 rounded (exact in f32).
            word |= u32(round(covered * 63.75)) << (8u * k);
        }
    }
    words[y * job.image.y + x0 / 4u] = word;
}
