// Shared by every arsynth shader module (prepended to mesh.wgsl and plane.wgsl): the frame's
// camera and lights (group 0), SH irradiance, the directional light's shadow map and the
// environment map.

struct Camera {
    view: mat4x4<f32>,        // camera_from_world
    proj: mat4x4<f32>,        // clip_from_camera (see conventions::Intrinsics::clip_from_camera)
    light_view_proj: mat4x4<f32>, // shadow clip space of the directional light (wgpu depth 0..1)
    light_dir: vec4<f32>,     // world direction the light travels in
    light_color: vec4<f32>,   // irradiance of the directional light, linear RGB
    camera_pos: vec4<f32>,    // world
    // x: depth bias in shadow NDC (0: shadows off), y: one shadow texel in metres, z: 1 / map size,
    // w: filter spacing in texels
    shadow: vec4<f32>,
    // x: environment radiance scale (0: none), y: its mip levels, z: its rotation (rad), w: shadow strength
    env: vec4<f32>,
    // Irradiance SH divided by π, RGB: diffuse = albedo × Σ sh[k] Y_k(n). Order as lighting/sh.rs.
    sh: array<vec4<f32>, 9>,
};

@group(0) @binding(0) var<uniform> camera: Camera;
@group(0) @binding(1) var shadow_map: texture_depth_2d;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;
@group(0) @binding(3) var env_map: texture_2d<f32>;
@group(0) @binding(4) var env_sampler: sampler;

const PI: f32 = 3.14159265;

// Ambient irradiance / π toward normal n (≥ 0: order 2 rings slightly negative at times).
// The basis of lighting/sh.rs, written out (local arrays are slow on software rasterizers).
fn ambient_irradiance(d: vec3<f32>) -> vec3<f32> {
    let e = camera.sh[0].rgb * 0.282095
        + camera.sh[1].rgb * (0.488603 * d.y)
        + camera.sh[2].rgb * (0.488603 * d.z)
        + camera.sh[3].rgb * (0.488603 * d.x)
        + camera.sh[4].rgb * (1.092548 * d.x * d.y)
        + camera.sh[5].rgb * (1.092548 * d.y * d.z)
        + camera.sh[6].rgb * (0.315392 * (3.0 * d.z * d.z - 1.0))
        + camera.sh[7].rgb * (1.092548 * d.x * d.z)
        + camera.sh[8].rgb * (0.546274 * (d.x * d.x - d.y * d.y));
    return max(e, vec3<f32>(0.0));
}

// Share of the directional light reaching world_pos (normal n): four comparison taps, each
// bilinear (2×2 texels), spread by the filter spacing, so the edge is soft; 1 outside the
// map or with shadows off.
fn shadow_visibility(world_pos: vec3<f32>, n: vec3<f32>) -> f32 {
    if (camera.shadow.x == 0.0) {
        return 1.0;
    }
    // Normal offset by 1.5 texels against shadow acne on surfaces facing the light.
    let p = camera.light_view_proj * vec4<f32>(world_pos + n * camera.shadow.y * 1.5, 1.0);
    let ndc = p.xyz / p.w;
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if (uv.x <= 0.0 || uv.y <= 0.0 || uv.x >= 1.0 || uv.y >= 1.0 || ndc.z >= 1.0) {
        return 1.0;
    }
    let s = camera.shadow.z * camera.shadow.w * 0.5;
    let z = ndc.z - camera.shadow.x;
    let lit = textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(-s, -s), z)
        + textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(s, -s), z)
        + textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(-s, s), z)
        + textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(s, s), z);
    return mix(1.0, lit * 0.25, camera.env.w);
}

// Environment radiance along world direction d, blurred by roughness (mip level).
fn environment_radiance(d: vec3<f32>, roughness: f32) -> vec3<f32> {
    let phi = atan2(d.x, -d.z) - camera.env.z;
    let u = fract(phi / (2.0 * PI) + 0.5);
    let v = acos(clamp(d.y, -1.0, 1.0)) / PI;
    let level = roughness * (camera.env.y - 1.0);
    return textureSampleLevel(env_map, env_sampler, vec2<f32>(u, v), level).rgb * camera.env.x;
}
