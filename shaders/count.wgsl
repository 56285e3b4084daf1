// Counts covered pixels per layer of the solo-coverage array (one layer per object), the
// denominator of each object's visibility. One job per dispatch z: a layer and the rectangle
// its silhouette was drawn in (scissored there, so nothing outside it is covered).

struct Job {
    origin_layer: vec4<u32>, // x, y of the rectangle, layer
    size: vec4<u32>,         // width, height
};

@group(0) @binding(0) var solo: texture_2d_array<u32>;
@group(0) @binding(1) var<storage, read_write> counts: array<atomic<u32>>;
// 32: conventions::MAX_OBJECTS_PER_FRAME.
@group(0) @binding(2) var<uniform> jobs: array<Job, 32>;

var<workgroup> local_count: atomic<u32>;

@compute @workgroup_size(16, 16, 1)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    if (li == 0u) {
        atomicStore(&local_count, 0u);
    }
    workgroupBarrier();
    let job = jobs[gid.z];
    let layer = job.origin_layer.z;
    if (gid.x < job.size.x && gid.y < job.size.y) {
        let p = vec2<i32>(job.origin_layer.xy + gid.xy);
        if (textureLoad(solo, p, i32(layer), 0).r != 0u) {
            atomicAdd(&local_count, 1u);
        }
    }
    workgroupBarrier();
    if (li == 0u) {
        atomicAdd(&counts[layer], atomicLoad(&local_count));
    }
}
