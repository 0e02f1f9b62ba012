// docksim's one pipeline: instances of meshes in the camera frame (mm), the pinhole
// projection of `camera.rs`, ambient + one directional Lambertian light (coloured),
// two-sided, and optional procedural textures (datasets' domain randomization).

struct Globals {
    // Camera frame → clip space.
    proj: mat4x4<f32>,
    // Unit vector toward the light, camera frame (w unused).
    to_light: vec4<f32>,
    // x: ambient, y: diffuse weight.
    shading: vec4<f32>,
    // The light's colour (rgb multipliers; w unused).
    light_colour: vec4<f32>,
    // The background (a scissored clear's colour; w = 1).
    background: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) colour: vec4<f32>,
    // Second albedo; w: pattern code (0 plain, 1 checker, 2 stripes, 3 noise).
    @location(7) colour2: vec4<f32>,
    // x: 1 / feature size (1/mm).
    @location(8) pattern: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // Lit colour: lighting per vertex (Gouraud). Every mesh here is flat-faced or a
    // cylinder with radial normals, so per-vertex lighting is exact on flat faces and
    // smooth on the round ones, and the fragment stage only writes the colour: a
    // software rasterizer's cost is per fragment.
    @location(0) colour: vec3<f32>,
    // The second albedo lit the same way, and the camera-frame position (mm) the
    // pattern is evaluated at.
    @location(1) colour2: vec3<f32>,
    @location(2) local: vec3<f32>,
    // x: pattern code, y: 1 / feature size.
    @location(3) @interpolate(flat) pattern: vec2<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let m = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let p = m * vec4<f32>(v.position, 1.0);
    var n = normalize((m * vec4<f32>(v.normal, 0.0)).xyz);
    // Two-sided: light the side that faces the camera (at the origin).
    if dot(n, -p.xyz) < 0.0 {
        n = -n;
    }
    let lambert = max(dot(n, g.to_light.xyz), 0.0);
    let shade = g.shading.x + g.shading.y * lambert;
    let light = g.light_colour.rgb;
    var out: VertexOut;
    out.clip = g.proj * p;
    out.colour = clamp(v.colour.rgb * shade * light, vec3<f32>(0.0), vec3<f32>(1.0));
    out.colour2 = clamp(v.colour2.rgb * shade * light, vec3<f32>(0.0), vec3<f32>(1.0));
    out.local = p.xyz;
    out.pattern = vec2<f32>(v.colour2.w, v.pattern.x);
    return out;
}

// A hash of an integer lattice point to 0..1 (integer arithmetic: the same on every
// adapter).
fn hash3(c: vec3<f32>) -> f32 {
    let i = vec3<i32>(c);
    var h = u32(i.x) * 73856093u ^ u32(i.y) * 19349663u ^ u32(i.z) * 83492791u;
    h = (h ^ (h >> 16u)) * 2246822519u;
    h = (h ^ (h >> 13u)) * 3266489917u;
    h = h ^ (h >> 16u);
    return f32(h & 0xffffffu) / 16777215.0;
}

// Trilinear value noise at q (lattice units), smoothstepped.
fn value_noise(q: vec3<f32>) -> f32 {
    let c = floor(q);
    let f = q - c;
    let u = f * f * (3.0 - 2.0 * f);
    let x00 = mix(hash3(c), hash3(c + vec3<f32>(1.0, 0.0, 0.0)), u.x);
    let x10 = mix(hash3(c + vec3<f32>(0.0, 1.0, 0.0)), hash3(c + vec3<f32>(1.0, 1.0, 0.0)), u.x);
    let x01 = mix(hash3(c + vec3<f32>(0.0, 0.0, 1.0)), hash3(c + vec3<f32>(1.0, 0.0, 1.0)), u.x);
    let x11 = mix(hash3(c + vec3<f32>(0.0, 1.0, 1.0)), hash3(c + vec3<f32>(1.0, 1.0, 1.0)), u.x);
    return mix(mix(x00, x10, u.y), mix(x01, x11, u.y), u.z);
}

@fragment
fn fs_main(f: VertexOut) -> @location(0) vec4<f32> {
    let kind = f.pattern.x;
    if kind < 0.5 {
        return vec4<f32>(f.colour, 1.0);
    }
    let q = f.local * f.pattern.y;
    var t = 0.0;
    if kind < 1.5 {
        let c = floor(q);
        t = abs(c.x + c.y + c.z) % 2.0;
    } else if kind < 2.5 {
        t = step(0.5, fract(q.x + 0.37 * q.y + 0.21 * q.z));
    } else {
        t = clamp(0.65 * value_noise(q) + 0.35 * value_noise(q * 4.0 + 17.0), 0.0, 1.0);
    }
    return vec4<f32>(mix(f.colour, f.colour2, t), 1.0);
}

// The plain pipeline (every instance without a texture: the closed loop's frames and all
// label passes): the same lighting, no texture inputs, so a software rasterizer
// interpolates one colour per fragment.
struct PlainIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) colour: vec4<f32>,
};

struct PlainOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec3<f32>,
};

@vertex
fn vs_plain(v: PlainIn) -> PlainOut {
    let m = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let p = m * vec4<f32>(v.position, 1.0);
    var n = normalize((m * vec4<f32>(v.normal, 0.0)).xyz);
    if dot(n, -p.xyz) < 0.0 {
        n = -n;
    }
    let lambert = max(dot(n, g.to_light.xyz), 0.0);
    let shade = g.shading.x + g.shading.y * lambert;
    var out: PlainOut;
    out.clip = g.proj * p;
    out.colour = clamp(v.colour.rgb * shade * g.light_colour.rgb, vec3<f32>(0.0), vec3<f32>(1.0));
    return out;
}

@fragment
fn fs_plain(f: PlainOut) -> @location(0) vec4<f32> {
    return vec4<f32>(f.colour, 1.0);
}

// Both label passes in one: tire ids to both targets (drawn first, the tires alone), the
// other bodies (drawn after, with the second target's writes masked off) to the first.
struct IdsOut {
    @location(0) visible: vec4<f32>,
    @location(1) unoccluded: vec4<f32>,
};

@fragment
fn fs_ids(f: PlainOut) -> IdsOut {
    var out: IdsOut;
    out.visible = vec4<f32>(f.colour, 1.0);
    out.unoccluded = out.visible;
    return out;
}

// A clear inside the scissor rectangle: one triangle over the whole viewport at the far
// plane (depth 1, the depth clear's value).
@vertex
fn vs_clear(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    return vec4<f32>(x, y, 1.0, 1.0);
}

@fragment
fn fs_clear_ids() -> IdsOut {
    var out: IdsOut;
    out.visible = g.background;
    out.unoccluded = g.background;
    return out;
}

// The camera frame's clear inside the scissor rectangle (one target).
@fragment
fn fs_clear() -> @location(0) vec4<f32> {
    return g.background;
}
