// The shadow catcher: the scene's horizontal planes, drawn over the background frame. Each
// fragment writes how much darker the real plane looks with the objects present:
// (ambient × contact visibility + sun × shadow visibility) / (ambient + sun), by luminance.
// Where no plane is drawn the target stays 1, and the CPU leaves those background pixels alone.

struct Footprint {
    centre_radius: vec4<f32>, // world centre of the object's footprint on the plane, falloff distance
    axis_a: vec4<f32>,        // unit axis in the plane, half size along it
    axis_b: vec4<f32>,
};

struct PlaneParams {
    // x: footprints, y: contact strength (0 = off), z: ambient and w: sun luminance on the
    // plane (its normal is the same everywhere, so the CPU evaluates them once)
    info: vec4<f32>,
    footprints: array<Footprint, 32>,
};

@group(1) @binding(0) var<uniform> plane: PlaneParams;

struct PlaneVertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
};

struct PlaneOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world_pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

@vertex
fn vs_plane(v: PlaneVertexIn) -> PlaneOut {
    var out: PlaneOut;
    out.clip = camera.proj * (camera.view * vec4<f32>(v.position, 1.0));
    out.world_pos = v.position;
    out.normal = v.normal;
    return out;
}

fn contact_visibility(p: vec3<f32>) -> f32 {
    var vis = 1.0;
    let n = i32(plane.info.x);
    for (var i = 0; i < n; i++) {
        let f = plane.footprints[i];
        let d = p - f.centre_radius.xyz;
        let local = abs(vec2<f32>(dot(d, f.axis_a.xyz), dot(d, f.axis_b.xyz)));
        let outside = length(max(local - vec2<f32>(f.axis_a.w, f.axis_b.w), vec2<f32>(0.0)));
        let r = outside / f.centre_radius.w;
        vis *= 1.0 - plane.info.y * exp(-r * r);
    }
    return vis;
}

@fragment
fn fs_plane(in: PlaneOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let ambient = plane.info.z;
    let sun = plane.info.w;
    let lit = ambient * contact_visibility(in.world_pos) + sun * shadow_visibility(in.world_pos, n);
    return vec4<f32>(clamp(lit / max(ambient + sun, 1e-6), 0.0, 1.0));
}
