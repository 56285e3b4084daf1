// Counts covered pixels per layer of the solo-coverage array (one layer per object),
// the denominator of each object's visibility.

@group(0) @binding(0) var solo: texture_2d_array<u32>;
@group(0) @binding(1) var<storage, read_write> counts: array<atomic<u32>>;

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
    let dims = textureDimensions(solo);
    if (gid.x < dims.x && gid.y < dims.y) {
        if (textureLoad(solo, vec2<i32>(gid.xy), i32(gid.z), 0).r != 0u) {
            atomicAdd(&local_count, 1u);
        }
    }
    workgroupBarrier();
    if (li == 0u) {
        atomicAdd(&counts[gid.z], atomicLoad(&local_count));
    }
}
