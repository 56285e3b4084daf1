// Holdouts: the real objects of a captured scene (prisms `import-capture` finds), drawn into
// the main pass so that they hide the objects behind them. They write what the clear writes
// (no NOCS, no depth, no colour) and the holdout id, which the CPU turns back into background
// and uses to take the objects' MSAA coverage and the planes' shade away there.

// (lighting.wgsl is prepended: the Camera uniform.)

const HOLDOUT_ID: u32 = 65535u;

@vertex
fn vs_holdout(@location(0) position: vec3<f32>) -> @builtin(position) @invariant vec4<f32> {
    return camera.proj * (camera.view * vec4<f32>(position, 1.0));
}

struct HoldoutOut {
    @location(0) id: u32,
    @location(1) nocs: vec4<f32>,
    @location(2) depth: u32,
    @location(3) color: vec4<f32>,
};

@fragment
fn fs_holdout() -> HoldoutOut {
    var out: HoldoutOut;
    out.id = HOLDOUT_ID;
    out.nocs = vec4<f32>(0.0);
    out.depth = 0u;
    out.color = vec4<f32>(0.0);
    return out;
}
