// docksim's one pipeline: instances of meshes in the camera frame (mm), the pinhole
// projection of `camera.rs`, ambient + one directional Lambertian light, two-sided.

struct Globals {
    // Camera frame → clip space.
    proj: mat4x4<f32>,
    // Unit vector toward the light, camera frame (w unused).
    to_light: vec4<f32>,
    // x: ambient, y: diffuse weight.
    shading: vec4<f32>,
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
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // Lit colour: lighting per vertex (Gouraud). Every mesh here is flat-faced or a
    // cylinder with radial normals, so per-vertex lighting is exact on flat faces and
    // smooth on the round ones, and the fragment stage only writes the colour: a
    // software rasterizer's cost is per fragment.
    @location(0) colour: vec3<f32>,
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
    var out: VertexOut;
    out.clip = g.proj * p;
    out.colour = clamp(v.colour.rgb * shade, vec3<f32>(0.0), vec3<f32>(1.0));
    return out;
}

@fragment
fn fs_main(f: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(f.colour, 1.0);
}
