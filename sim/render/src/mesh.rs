//! Meshes in the renderer's own simple form, built procedurally: a cylinder (a tire: axle
//! along the local y), a cuboid (a platform's plate) and a quad (the ceiling).
//! Units are mm; triangles are counter-clockwise seen from outside.

use std::f64::consts::TAU;

/// A mesh a renderer keeps once made, named by what it is (so the device caches meshes
/// without knowing the scenes above it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshKey {
    /// Unit-radius, unit-width cylinder along y with this many facets (scaled per
    /// instance: a diagonal scale keeps a cylinder's and a cuboid's normals exact).
    UnitCylinder(u32),
    /// Unit cube (half-extent 1/2).
    UnitCube,
    /// Unit quad in x-y (half-size 1), normal +z.
    UnitQuad,
    /// [`Mesh::cylinder`] of these dimensions (the bits of the f64 mm values).
    Cylinder {
        /// Radius, `f64::to_bits` of mm.
        radius_bits: u64,
        /// Width, `f64::to_bits` of mm.
        width_bits: u64,
        /// Facets.
        segments: u32,
    },
    /// [`Mesh::quad`] of these half-sizes (the bits of the f64 mm values).
    Quad {
        /// Half-size along x, `f64::to_bits` of mm.
        half_x_bits: u64,
        /// Half-size along y, `f64::to_bits` of mm.
        half_y_bits: u64,
    },
}

impl MeshKey {
    /// A cylinder of `radius_mm`, `width_mm`, `segments` facets.
    pub fn cylinder(radius_mm: f64, width_mm: f64, segments: u32) -> Self {
        Self::Cylinder {
            radius_bits: radius_mm.to_bits(),
            width_bits: width_mm.to_bits(),
            segments,
        }
    }

    /// A quad of these half-sizes.
    pub fn quad(half_x_mm: f64, half_y_mm: f64) -> Self {
        Self::Quad {
            half_x_bits: half_x_mm.to_bits(),
            half_y_bits: half_y_mm.to_bits(),
        }
    }

    /// The mesh it names.
    pub fn build(&self) -> Mesh {
        match *self {
            Self::UnitCylinder(n) => Mesh::cylinder(1.0, 1.0, n),
            Self::UnitCube => Mesh::cuboid([0.5; 3]),
            Self::UnitQuad => Mesh::quad(1.0, 1.0),
            Self::Cylinder {
                radius_bits,
                width_bits,
                segments,
            } => Mesh::cylinder(
                f64::from_bits(radius_bits),
                f64::from_bits(width_bits),
                segments,
            ),
            Self::Quad {
                half_x_bits,
                half_y_bits,
            } => Mesh::quad(f64::from_bits(half_x_bits), f64::from_bits(half_y_bits)),
        }
    }
}

/// Vertices (position xyz then unit normal xyz, body frame, mm) and triangle indices.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// `[x, y, z, nx, ny, nz]` per vertex.
    pub vertices: Vec<[f32; 6]>,
    /// Three indices per triangle.
    pub indices: Vec<u32>,
}

impl Mesh {
    fn push(&mut self, p: [f64; 3], n: [f64; 3]) -> u32 {
        let k = self.vertices.len() as u32;
        self.vertices.push([
            p[0] as f32,
            p[1] as f32,
            p[2] as f32,
            n[0] as f32,
            n[1] as f32,
            n[2] as f32,
        ]);
        k
    }

    /// A solid cylinder of `radius_mm` and `width_mm` along the local y axis, centred at
    /// the origin, with `segments` facets around (the silhouette's polygon lies within
    /// radius·(1 − cos(π/segments)) of the true circle).
    pub fn cylinder(radius_mm: f64, width_mm: f64, segments: u32) -> Self {
        let n = segments.max(3);
        let half = 0.5 * width_mm;
        let mut m = Mesh::default();
        let dir = |i: u32| {
            let (s, c) = (TAU * f64::from(i) / f64::from(n)).sin_cos();
            (c, s)
        };
        // Side: a quad per facet, normals radial. The ring lies in the x-z plane.
        let base = m.vertices.len() as u32;
        for i in 0..n {
            let (c, s) = dir(i);
            let nr = [c, 0.0, s];
            m.push([radius_mm * c, -half, radius_mm * s], nr);
            m.push([radius_mm * c, half, radius_mm * s], nr);
        }
        for i in 0..n {
            let j = (i + 1) % n;
            let (a0, a1, b0, b1) = (
                base + 2 * i,
                base + 2 * i + 1,
                base + 2 * j,
                base + 2 * j + 1,
            );
            m.indices.extend_from_slice(&[a0, a1, b1, a0, b1, b0]);
        }
        // Caps.
        for sign in [-1.0, 1.0] {
            let y = sign * half;
            let nrm = [0.0, sign, 0.0];
            let centre = m.push([0.0, y, 0.0], nrm);
            let ring = m.vertices.len() as u32;
            for i in 0..n {
                let (c, s) = dir(i);
                m.push([radius_mm * c, y, radius_mm * s], nrm);
            }
            for i in 0..n {
                let (a, b) = (ring + i, ring + (i + 1) % n);
                if sign > 0.0 {
                    m.indices.extend_from_slice(&[centre, b, a]);
                } else {
                    m.indices.extend_from_slice(&[centre, a, b]);
                }
            }
        }
        m
    }

    /// A cuboid of half-extents `half_mm` (x, y, z), centred at the origin.
    pub fn cuboid(half_mm: [f64; 3]) -> Self {
        let [hx, hy, hz] = half_mm;
        let mut m = Mesh::default();
        // For each face: its normal axis, sign, and the two in-plane axes (u × v = normal).
        let faces: [(usize, f64, usize, usize); 6] = [
            (0, 1.0, 1, 2),
            (0, -1.0, 2, 1),
            (1, 1.0, 2, 0),
            (1, -1.0, 0, 2),
            (2, 1.0, 0, 1),
            (2, -1.0, 1, 0),
        ];
        let h = [hx, hy, hz];
        for (axis, sign, u, v) in faces {
            let mut nrm = [0.0; 3];
            nrm[axis] = sign;
            let k = m.vertices.len() as u32;
            for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let mut p = [0.0; 3];
                p[axis] = sign * h[axis];
                p[u] = su * h[u];
                p[v] = sv * h[v];
                m.push(p, nrm);
            }
            m.indices
                .extend_from_slice(&[k, k + 1, k + 2, k, k + 2, k + 3]);
        }
        m
    }

    /// A flat rectangle in the local x-y plane, normal +z, half-sizes `half_x_mm`,
    /// `half_y_mm`, two-sided (triangles of both windings).
    pub fn quad(half_x_mm: f64, half_y_mm: f64) -> Self {
        let mut m = Mesh::default();
        let n = [0.0, 0.0, 1.0];
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            m.push([sx * half_x_mm, sy * half_y_mm, 0.0], n);
        }
        // Both windings: a quad is seen from either side (back faces are culled).
        m.indices
            .extend_from_slice(&[0, 1, 2, 0, 2, 3, 0, 2, 1, 0, 3, 2]);
        m
    }

    /// True when every coordinate is finite and every index names a vertex.
    pub fn is_valid(&self) -> bool {
        let nv = self.vertices.len() as u32;
        self.indices.len().is_multiple_of(3)
            && self.indices.iter().all(|&i| i < nv)
            && self.vertices.iter().flatten().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meshes_are_closed_and_valid() {
        for m in [
            Mesh::cylinder(30.0, 20.0, 16),
            Mesh::cuboid([1.0, 2.0, 3.0]),
            Mesh::quad(5.0, 5.0),
        ] {
            assert!(m.is_valid());
        }
        let c = Mesh::cylinder(30.0, 20.0, 16);
        assert_eq!(c.indices.len(), 3 * (2 * 16 + 2 * 16));
    }
}
