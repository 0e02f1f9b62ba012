//! The testbed's cylinder colliders: Parry's [`Cylinder`], with its world AABB computed
//! from three support points instead of six.
//!
//! Parry bounds a cylinder by six support points, one each way along the world's axes
//! (`bounding_volume::details::support_map_aabb`). Every moving cylinder (the rigs'
//! discs, the tires, the struts and axles) is bounded again each step, and that was 15 %
//! of a whole-testbed step (`perf record` of `cargo bench -p sim --bench physics`). A
//! cylinder is symmetric about its centre, and so is every operation of the support
//! point: the direction turned into the body frame, the radial part normalised and
//! scaled, the axial part's sign, the point turned back. Each of those is odd in its
//! input under IEEE arithmetic (a product or a sum of negated terms is the negated
//! result, exactly), so the support point toward −e is the centre less the offset
//! toward +e, bit for bit, and the box is [`SymmetricCylinder::aabb`] with half the work.
//! Everything else (contacts, intersections, rays, mass) is the wrapped cylinder's own
//! code, so no contact and no step changes; `the_aabb_is_parrys_bit_for_bit` checks the
//! box against Parry's.

use rapier3d::parry::bounding_volume::{Aabb, BoundingSphere};
use rapier3d::parry::mass_properties::MassProperties;
use rapier3d::parry::math::{Pose, Real, Vector};
use rapier3d::parry::query::{PointProjection, PointQuery, Ray, RayCast, RayIntersection};
use rapier3d::parry::shape::{
    Cylinder, FeatureId, PolygonalFeature, PolygonalFeatureMap, Shape, ShapeType, SupportMap,
    TypedShape,
};
use rapier3d::prelude::{ColliderBuilder, SharedShape};

/// A Parry [`Cylinder`] (axis along its local y) whose world AABB takes three support
/// points (module docs); every other query is the cylinder's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SymmetricCylinder(pub Cylinder);

/// A collider builder for a cylinder of `half_height` and `radius` (m) along its local y,
/// as `ColliderBuilder::cylinder` builds it.
pub fn cylinder_collider(half_height: Real, radius: Real) -> ColliderBuilder {
    ColliderBuilder::new(SharedShape::new(SymmetricCylinder(Cylinder::new(
        half_height,
        radius,
    ))))
}

/// The cylinder of a collider's shape, whichever of the two types holds it.
pub fn cylinder_of(shape: &dyn Shape) -> Option<&Cylinder> {
    shape
        .as_shape::<SymmetricCylinder>()
        .map(|c| &c.0)
        .or_else(|| shape.as_cylinder())
}

impl SymmetricCylinder {
    /// The world AABB at `pose`: Parry's `support_map_aabb` of the cylinder, from the
    /// support point toward +e_d alone for each axis d (the one toward −e_d is the centre
    /// less the same offset).
    pub fn aabb(&self, pose: &Pose) -> Aabb {
        let inverse = pose.rotation.inverse();
        let t = pose.translation;
        let offset = |d: Vector| pose.rotation * self.0.local_support_point(inverse * d);
        let (x, y, z) = (
            offset(Vector::X).x,
            offset(Vector::Y).y,
            offset(Vector::Z).z,
        );
        Aabb::new(
            Vector::new(t.x - x, t.y - y, t.z - z),
            Vector::new(t.x + x, t.y + y, t.z + z),
        )
    }
}

impl Shape for SymmetricCylinder {
    fn clone_dyn(&self) -> Box<dyn Shape> {
        Box::new(*self)
    }

    fn scale_dyn(&self, scale: Vector, num_subdivisions: u32) -> Option<Box<dyn Shape>> {
        self.0.scale_dyn(scale, num_subdivisions)
    }

    fn compute_local_aabb(&self) -> Aabb {
        self.0.compute_local_aabb()
    }

    fn compute_local_bounding_sphere(&self) -> BoundingSphere {
        self.0.compute_local_bounding_sphere()
    }

    fn compute_aabb(&self, position: &Pose) -> Aabb {
        self.aabb(position)
    }

    fn mass_properties(&self, density: Real) -> MassProperties {
        self.0.mass_properties(density)
    }

    fn is_convex(&self) -> bool {
        self.0.is_convex()
    }

    fn shape_type(&self) -> ShapeType {
        ShapeType::Custom
    }

    fn as_typed_shape(&self) -> TypedShape<'_> {
        TypedShape::Custom(self)
    }

    fn ccd_thickness(&self) -> Real {
        self.0.ccd_thickness()
    }

    fn ccd_angular_thickness(&self) -> Real {
        self.0.ccd_angular_thickness()
    }

    fn as_support_map(&self) -> Option<&dyn SupportMap> {
        Some(&self.0)
    }

    fn as_polygonal_feature_map(&self) -> Option<(&dyn PolygonalFeatureMap, Real)> {
        self.0.as_polygonal_feature_map()
    }
}

impl PointQuery for SymmetricCylinder {
    fn project_local_point(&self, pt: Vector, solid: bool) -> PointProjection {
        self.0.project_local_point(pt, solid)
    }

    fn project_local_point_and_get_feature(&self, pt: Vector) -> (PointProjection, FeatureId) {
        self.0.project_local_point_and_get_feature(pt)
    }

    fn project_local_point_with_max_dist(
        &self,
        pt: Vector,
        solid: bool,
        max_dist: Real,
    ) -> Option<PointProjection> {
        self.0
            .project_local_point_with_max_dist(pt, solid, max_dist)
    }

    fn distance_to_local_point(&self, pt: Vector, solid: bool) -> Real {
        self.0.distance_to_local_point(pt, solid)
    }

    fn contains_local_point(&self, pt: Vector) -> bool {
        self.0.contains_local_point(pt)
    }
}

impl RayCast for SymmetricCylinder {
    fn cast_local_ray(&self, ray: &Ray, max_time_of_impact: Real, solid: bool) -> Option<Real> {
        self.0.cast_local_ray(ray, max_time_of_impact, solid)
    }

    fn cast_local_ray_and_get_normal(
        &self,
        ray: &Ray,
        max_time_of_impact: Real,
        solid: bool,
    ) -> Option<RayIntersection> {
        self.0
            .cast_local_ray_and_get_normal(ray, max_time_of_impact, solid)
    }

    fn intersects_local_ray(&self, ray: &Ray, max_time_of_impact: Real) -> bool {
        self.0.intersects_local_ray(ray, max_time_of_impact)
    }
}

impl SupportMap for SymmetricCylinder {
    fn local_support_point(&self, dir: Vector) -> Vector {
        self.0.local_support_point(dir)
    }

    fn local_support_point_toward(&self, dir: Vector) -> Vector {
        self.0.local_support_point_toward(dir)
    }
}

impl PolygonalFeatureMap for SymmetricCylinder {
    fn local_support_feature(&self, dir: Vector, out_feature: &mut PolygonalFeature) {
        self.0.local_support_feature(dir, out_feature)
    }

    fn local_support_feature_toward(
        &self,
        dir: Vector,
        hint: Vector,
        out_feature: &mut PolygonalFeature,
    ) {
        self.0.local_support_feature_toward(dir, hint, out_feature)
    }

    fn is_convex_polyhedron(&self) -> bool {
        self.0.is_convex_polyhedron()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rapier3d::parry::bounding_volume::details::support_map_aabb;
    use rapier3d::parry::math::Rotation;

    fn same_bits(a: &Aabb, b: &Aabb) -> bool {
        let bits = |v: Vector| v.to_array().map(f32::to_bits);
        bits(a.mins) == bits(b.mins) && bits(a.maxs) == bits(b.maxs)
    }

    #[test]
    fn the_aabb_is_parrys_bit_for_bit() {
        // A deterministic sweep of shapes and poses: axes along and across the world's
        // (zero and negative-zero components), and a million pseudo-random turns.
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let axis_poses = [
            Rotation::IDENTITY,
            Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
            Rotation::from_rotation_x(-std::f32::consts::FRAC_PI_2),
            Rotation::from_rotation_z(std::f32::consts::FRAC_PI_2),
            Rotation::from_rotation_y(std::f32::consts::PI),
            Rotation::from_xyzw(0.0, 0.0, 0.0, -1.0),
        ];
        for i in 0..1_000_000 {
            let cylinder = Cylinder::new(0.001 + 0.3 * next(), 0.001 + 0.3 * next());
            let rotation = if i < axis_poses.len() {
                axis_poses[i]
            } else {
                let q = [next() - 0.5, next() - 0.5, next() - 0.5, next() - 0.5];
                let n = q.iter().map(|c| c * c).sum::<f32>().sqrt();
                Rotation::from_xyzw(q[0] / n, q[1] / n, q[2] / n, q[3] / n)
            };
            let translation = Vector::new(next() - 0.5, next() - 0.5, next() - 0.5) * 4.0;
            let pose = Pose::from_parts(translation, rotation);
            let ours = SymmetricCylinder(cylinder).compute_aabb(&pose);
            let parrys = support_map_aabb(&pose, &cylinder);
            assert!(
                same_bits(&ours, &parrys),
                "pose {pose:?}, {cylinder:?}: {ours:?} against {parrys:?}"
            );
        }
    }

    /// The contact manifolds and intersection tests Rapier's narrow phase asks Parry's
    /// dispatcher for, against the testbed's other shapes (a cuboid, a ball, another
    /// cylinder), over poses that touch, overlap and miss: the same as the bare
    /// cylinder's, bit for bit.
    #[test]
    fn contacts_are_the_cylinders() {
        use rapier3d::parry::query::{
            ContactManifold, DefaultQueryDispatcher, PersistentQueryDispatcher, QueryDispatcher,
        };
        use rapier3d::parry::shape::{Ball, Cuboid};
        let c = Cylinder::new(0.02, 0.05);
        let others: [Box<dyn Shape>; 4] = [
            Box::new(Cuboid::new(Vector::new(0.03, 0.01, 0.04))),
            Box::new(Ball::new(0.01)),
            Box::new(Cylinder::new(0.03, 0.02)),
            Box::new(SymmetricCylinder(Cylinder::new(0.03, 0.02))),
        ];
        let manifolds = |a: &dyn Shape, b: &dyn Shape, pos12: &Pose| {
            let mut m: Vec<ContactManifold<(), ()>> = Vec::new();
            let mut ws = None;
            DefaultQueryDispatcher
                .contact_manifolds(pos12, a, b, 0.002, &mut m, &mut ws)
                .expect("supported");
            m.iter()
                .map(|m| {
                    let pts: Vec<_> = m
                        .points
                        .iter()
                        .map(|p| (p.local_p1, p.local_p2, p.dist))
                        .collect();
                    (m.local_n1, m.local_n2, pts)
                })
                .collect::<Vec<_>>()
        };
        let mut contacts = 0;
        for i in 0..2000u32 {
            let f = |k: u32| {
                ((i.wrapping_mul(2_654_435_761).rotate_left(k) >> 8) as f32 / (1u32 << 24) as f32)
                    - 0.5
            };
            let pos12 = Pose::from_parts(
                Vector::new(f(1), f(7), f(13)) * 0.15,
                Rotation::from_scaled_axis(Vector::new(f(3), f(11), f(19)) * 6.0),
            );
            for o in &others {
                let ours = manifolds(&SymmetricCylinder(c), o.as_ref(), &pos12);
                assert_eq!(ours, manifolds(&c, o.as_ref(), &pos12), "pose {pos12:?}");
                assert_eq!(
                    manifolds(o.as_ref(), &SymmetricCylinder(c), &pos12),
                    manifolds(o.as_ref(), &c, &pos12)
                );
                let hit = |a: &dyn Shape| {
                    DefaultQueryDispatcher
                        .intersection_test(&pos12, a, o.as_ref())
                        .map(|h| h.intersecting)
                };
                assert_eq!(hit(&SymmetricCylinder(c)), hit(&c));
                contacts += ours.iter().map(|m| m.2.len()).sum::<usize>();
            }
        }
        // The poses touch and overlap often enough to test something.
        assert!(contacts > 1000, "{contacts} contact points");
    }

    #[test]
    fn queries_are_the_cylinders() {
        let c = Cylinder::new(0.02, 0.05);
        let s = SymmetricCylinder(c);
        let pose = Pose::from_parts(
            Vector::new(0.1, -0.2, 0.3),
            Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
        );
        assert_eq!(s.mass_properties(1000.0), c.mass_properties(1000.0));
        assert_eq!(s.compute_local_aabb(), c.compute_local_aabb());
        let p = Vector::new(0.12, -0.19, 0.31);
        let (a, b) = (
            s.project_point(&pose, p, false),
            c.project_point(&pose, p, false),
        );
        assert_eq!((a.point, a.is_inside), (b.point, b.is_inside));
        let ray = Ray::new(Vector::new(0.1, -0.2, 1.0), Vector::new(0.0, 0.0, -1.0));
        assert_eq!(
            s.cast_ray(&pose, &ray, 10.0, true),
            c.cast_ray(&pose, &ray, 10.0, true)
        );
        assert_eq!(cylinder_of(&s), Some(&c));
        assert_eq!(cylinder_of(&c), Some(&c));
        assert!(s.as_support_map().is_some() && s.as_polygonal_feature_map().is_some());
    }
}
