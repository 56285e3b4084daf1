// arsynth mesh shaders. One vertex stage, three fragment stages:
//  - fs_main:     one sample at the pixel centre: instance id, NOCS, depth (−Z, metres), never
//                 blended, and the shaded colour (PBR metallic-roughness, SH ambient, one
//                 shadowed directional light, environment reflections), all of the same surface point;
//  - vs_shadow:   depth from the directional light (the shadow map);
//  - fs_coverage: multisampled silhouette coverage, the anti-aliasing weight of the colour
//                 (shading runs once per pixel, not once per sample);
//  - fs_solo:     coverage of one object alone (for visibility).

// (lighting.wgsl is prepended: the Camera uniform, SH, shadows, environment.)

struct Instance {
    model: mat4x4<f32>,       // world_from_object (canonical frame, instance scale included)
    normal_matrix: mat4x4<f32>,
    nocs: vec4<f32>,          // x: 1 / ‖box diagonal‖ of the canonical (unscaled) mesh
    id: vec4<u32>,            // x: instance id (mask value)
    tint: vec4<f32>,          // material variation: base-colour factor (rgb)
    pbr_scale: vec4<f32>,     // material variation: x roughness, y specular (F0) multipliers
};

struct MaterialParams {
    base_color: vec4<f32>,
    // metallic, roughness, normal scale, occlusion strength
    pbr: vec4<f32>,
    // has metallic-roughness, normal, occlusion texture: untextured slots are not sampled
    // (texture sampling dominates shading cost on software rasterizers).
    has: vec4<u32>,
};

@group(1) @binding(0) var<uniform> instance: Instance;
@group(2) @binding(0) var<uniform> material: MaterialParams;
@group(2) @binding(1) var base_color_tex: texture_2d<f32>;
@group(2) @binding(2) var metallic_roughness_tex: texture_2d<f32>;
@group(2) @binding(3) var normal_tex: texture_2d<f32>;
@group(2) @binding(4) var occlusion_tex: texture_2d<f32>;
@group(2) @binding(5) var tex_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
};

struct VertexOut {
    // Invariant: every pass must rasterize exactly the same pixels (mask, solo coverage, MSAA coverage).
    @builtin(position) @invariant clip: vec4<f32>,
    @location(0) world_pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) nocs: vec3<f32>,
    @location(4) depth: f32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let world = instance.model * vec4<f32>(v.position, 1.0);
    let cam = camera.view * world;
    var out: VertexOut;
    out.clip = camera.proj * cam;
    out.world_pos = world.xyz;
    out.normal = (instance.normal_matrix * vec4<f32>(v.normal, 0.0)).xyz;
    out.uv = v.uv;
    // NOCS is affine in the object-frame position, so perspective-correct interpolation is exact.
    out.nocs = v.position * instance.nocs.x + vec3<f32>(0.5);
    out.depth = -cam.z;
    return out;
}

// Position only, for the passes that need coverage and nothing else.
@vertex
fn vs_position(v: VertexIn) -> @builtin(position) @invariant vec4<f32> {
    return camera.proj * (camera.view * (instance.model * vec4<f32>(v.position, 1.0)));
}

struct MainOut {
    @location(0) id: u32,
    @location(1) nocs: vec4<f32>,
    // −Z as the bits of an f32 (R32Float is not renderable on every backend).
    @location(2) depth: u32,
    @location(3) color: vec4<f32>,
};

@fragment
fn fs_main(in: VertexOut) -> MainOut {
    var out: MainOut;
    out.id = instance.id.x;
    out.nocs = vec4<f32>(in.nocs, 1.0);
    out.depth = bitcast<u32>(in.depth);
    out.color = vec4<f32>(shade(in), 1.0);
    return out;
}

@vertex
fn vs_shadow(v: VertexIn) -> @builtin(position) vec4<f32> {
    return camera.light_view_proj * (instance.model * vec4<f32>(v.position, 1.0));
}

@fragment
fn fs_coverage() -> @location(0) vec4<f32> {
    return vec4<f32>(1.0);
}

@fragment
fn fs_solo() -> @location(0) u32 {
    return 1u;
}


fn distribution_ggx(n_dot_h: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
    return a2 / (PI * d * d);
}

fn visibility_smith(n_dot_v: f32, n_dot_l: f32, alpha: f32) -> f32 {
    let k = alpha * 0.5;
    let gv = n_dot_v / (n_dot_v * (1.0 - k) + k);
    let gl = n_dot_l / (n_dot_l * (1.0 - k) + k);
    return gv * gl / max(4.0 * n_dot_v * n_dot_l, 1e-4);
}

// Normal mapping without stored tangents: a cotangent frame from screen-space derivatives.
fn perturb_normal(n: vec3<f32>, p: vec3<f32>, uv: vec2<f32>, sampled: vec3<f32>) -> vec3<f32> {
    let dp1 = dpdx(p);
    let dp2 = dpdy(p);
    let duv1 = dpdx(uv);
    let duv2 = dpdy(uv);
    let dp2perp = cross(dp2, n);
    let dp1perp = cross(n, dp1);
    let t = dp2perp * duv1.x + dp1perp * duv2.x;
    let b = dp2perp * duv1.y + dp1perp * duv2.y;
    let scale = max(dot(t, t), dot(b, b));
    if (scale < 1e-20) {
        return n;
    }
    let invmax = inverseSqrt(scale);
    let tbn = mat3x3<f32>(t * invmax, b * invmax, n);
    let m = vec3<f32>(sampled.xy * material.pbr.z, sampled.z);
    return normalize(tbn * m);
}

fn shade(in: VertexOut) -> vec3<f32> {
    let base_tex = textureSample(base_color_tex, tex_sampler, in.uv);
    var mr = vec4<f32>(1.0);
    if (material.has.x != 0u) {
        mr = textureSample(metallic_roughness_tex, tex_sampler, in.uv);
    }
    var occ = 1.0;
    if (material.has.z != 0u) {
        occ = textureSample(occlusion_tex, tex_sampler, in.uv).r;
    }

    let albedo = min((material.base_color * base_tex).rgb * instance.tint.rgb, vec3<f32>(1.0));
    let metallic = clamp(material.pbr.x * mr.b, 0.0, 1.0);
    let roughness = clamp(material.pbr.y * mr.g * instance.pbr_scale.x, 0.04, 1.0);
    let ao = mix(1.0, occ, material.pbr.w);

    let v = normalize(camera.camera_pos.xyz - in.world_pos);
    var n = normalize(in.normal);
    // Two-sided: scans are often open and their winding is not to be trusted.
    if (dot(n, v) < 0.0) {
        n = -n;
    }
    if (material.has.y != 0u) {
        let nmap = textureSample(normal_tex, tex_sampler, in.uv).xyz * 2.0 - vec3<f32>(1.0);
        n = perturb_normal(n, in.world_pos, in.uv, nmap);
    }
    let l = normalize(-camera.light_dir.xyz);
    let h = normalize(l + v);
    let n_dot_l = max(dot(n, l), 0.0);
    let n_dot_v = max(dot(n, v), 1e-3);
    let n_dot_h = max(dot(n, h), 0.0);
    let alpha = roughness * roughness;
    let f0 = min(mix(vec3<f32>(0.04), albedo, metallic) * instance.pbr_scale.y, vec3<f32>(1.0));
    let fresnel = f0 + (vec3<f32>(1.0) - f0) * pow(1.0 - max(dot(h, v), 0.0), 5.0);
    let specular = fresnel * distribution_ggx(n_dot_h, alpha) * visibility_smith(n_dot_v, n_dot_l, alpha);
    let diffuse = (vec3<f32>(1.0) - fresnel) * (1.0 - metallic) * albedo / PI;
    let direct = (diffuse + specular) * camera.light_color.rgb * n_dot_l * shadow_visibility(in.world_pos, n);
    // Ambient: SH irradiance for the diffuse part; the reflection from the environment map
    // (mip by roughness), or the SH toward the mirror direction without one, weighted by
    // Karis's analytic split-sum approximation.
    let r = reflect(-v, n);
    var reflected = ambient_irradiance(r);
    if (camera.env.x > 0.0) {
        reflected = environment_radiance(r, roughness);
    }
    let c0 = vec4<f32>(-1.0, -0.0275, -0.572, 0.022);
    let c1 = vec4<f32>(1.0, 0.0425, 1.04, -0.04);
    let rr = roughness * c0 + c1;
    let a004 = min(rr.x * rr.x, exp2(-9.28 * n_dot_v)) * rr.x + rr.y;
    let ab = vec2<f32>(-1.04, 1.04) * a004 + rr.zw;
    let ambient = ao * ((1.0 - metallic) * albedo * ambient_irradiance(n) + (f0 * ab.x + ab.y) * reflected);
    return min(direct + ambient, vec3<f32>(1.0));
}
