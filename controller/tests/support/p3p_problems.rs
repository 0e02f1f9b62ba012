// Random P3P problems shared by the P3P unit tests, the bench and the statistics example
// (each `include!`s this file into a `problems` module): the gear's model triangle, random
// triangles, poses in front of the camera, and the depth equations' conditioning.

use glam::{DMat3, DQuat, DVec3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The reference gear's keypoints A, B, C in its frame, mm.
pub const GEAR: [DVec3; 3] = [
    DVec3::new(-140.83, 0.0, 0.0),
    DVec3::new(99.17, 100.0, 0.0),
    DVec3::new(99.17, -100.0, 0.0),
];
pub struct Problem {
    pub model: [DVec3; 3],
    pub bearings: [DVec3; 3],
    pub points: [DVec3; 3],
}

pub fn random_rotation(rng: &mut ChaCha8Rng) -> DMat3 {
    let mut n = || rng.sample::<f64, _>(StandardNormal);
    DMat3::from_quat(DQuat::from_xyzw(n(), n(), n(), n()).normalize())
}

/// Random triangle in a 300 mm cube: sides >= 50 mm, angles >= 10°, moved by up to
/// `offset_mm` per axis (0: no offset drawn).
pub fn random_model(rng: &mut ChaCha8Rng, offset_mm: f64) -> [DVec3; 3] {
    loop {
        let mut p = || {
            DVec3::new(
                rng.random_range(-150.0..150.0),
                rng.random_range(-150.0..150.0),
                rng.random_range(-150.0..150.0),
            )
        };
        let m = [p(), p(), p()];
        let ok = (0..3).all(|i| {
            let (a, b, c) = (m[i], m[(i + 1) % 3], m[(i + 2) % 3]);
            (b - a).length() >= 50.0 && (b - a).angle_between(c - a) >= 10f64.to_radians()
        });
        if ok {
            if offset_mm <= 0.0 {
                return m;
            }
            let off = DVec3::new(
                rng.random_range(-offset_mm..offset_mm),
                rng.random_range(-offset_mm..offset_mm),
                rng.random_range(-offset_mm..offset_mm),
            );
            return [m[0] + off, m[1] + off, m[2] + off];
        }
    }
}

/// Random rotation, model centroid 260-520 mm away within 30° of the optical axis, all points
/// at z > 20 mm; bearings are image-plane points (x/z, y/z, 1) (not normalized).
pub fn random_problem(rng: &mut ChaCha8Rng, model: [DVec3; 3]) -> Problem {
    let centroid = (model[0] + model[1] + model[2]) / 3.0;
    loop {
        let r = random_rotation(rng);
        let d = rng.random_range(260.0..520.0);
        let cos_t = 1.0 - rng.random::<f64>() * (1.0 - 30f64.to_radians().cos());
        let phi = rng.random_range(0.0..std::f64::consts::TAU);
        let sin_t = (1.0 - cos_t * cos_t).sqrt();
        let dir = DVec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t);
        let t = d * dir - r * centroid;
        let points = model.map(|m| r * m + t);
        if points.iter().all(|p| p.z > 20.0) {
            return Problem {
                model,
                bearings: points.map(|p| p / p.z),
                points,
            };
        }
    }
}

/// Conditioning of the depth equations at the true depths: |det J| / Π |rows of J|.
pub fn conditioning(p: &Problem) -> f64 {
    let y = p.points.map(|q| q.normalize());
    let l = p.points.map(|q| q.length());
    let c = [y[0].dot(y[1]), y[0].dot(y[2]), y[1].dot(y[2])];
    let rows = [
        DVec3::new(l[0] - c[0] * l[1], l[1] - c[0] * l[0], 0.0),
        DVec3::new(l[0] - c[1] * l[2], 0.0, l[2] - c[1] * l[0]),
        DVec3::new(0.0, l[1] - c[2] * l[2], l[2] - c[2] * l[1]),
    ];
    let det = DMat3::from_cols(rows[0], rows[1], rows[2]).determinant();
    det.abs() / (rows[0].length() * rows[1].length() * rows[2].length())
}
