//! Spatial (6-D) vectors in Plücker coordinates, all about one frame's origin: a motion is
//! `[ω; v_O]` (angular velocity, velocity of the body point at the origin), a force
//! `[n_O; f]` (moment about the origin, force). Their pairing `mᵀ·f` is power.

use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3, Vector6};

pub(crate) type Motion = Vector6<f64>;
pub(crate) type Force = Vector6<f64>;
pub(crate) type Inertia = Matrix6<f64>;

fn split(v: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (v.fixed_rows::<3>(0).into(), v.fixed_rows::<3>(3).into())
}

fn join(top: Vector3<f64>, bottom: Vector3<f64>) -> Vector6<f64> {
    Vector6::new(top.x, top.y, top.z, bottom.x, bottom.y, bottom.z)
}

/// The unit motion of a revolute joint about the axis through `point` with direction `axis`.
pub(crate) fn revolute(point: &Vector3<f64>, axis: &Vector3<f64>) -> Motion {
    join(*axis, point.cross(axis))
}

/// `v × m`: the rate of change of motion `m` carried along by a body moving with `v`.
pub(crate) fn cross_motion(v: &Motion, m: &Motion) -> Motion {
    let ((w, vo), (a, b)) = (split(v), split(m));
    join(w.cross(&a), w.cross(&b) + vo.cross(&a))
}

/// `v ×* f`: the same for a force.
pub(crate) fn cross_force(v: &Motion, f: &Force) -> Force {
    let ((w, vo), (n, fl)) = (split(v), split(f));
    join(w.cross(&n) + vo.cross(&fl), w.cross(&fl))
}

/// The spatial inertia about the origin of a body of `mass_kg` whose centre of mass is at
/// `com_m`, with rotational inertia `inertia_com` about the centre of mass (same axes).
pub(crate) fn inertia(mass_kg: f64, com_m: &Vector3<f64>, inertia_com: &Matrix3<f64>) -> Inertia {
    let c = com_m.cross_matrix();
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(inertia_com + mass_kg * c * c.transpose()));
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(mass_kg * c));
    out.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(mass_kg * c.transpose()));
    out.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(mass_kg * Matrix3::identity()));
    out
}

/// An inertia given in a frame whose pose in the outer frame is `pose`, expressed in the outer
/// frame: `Xᵀ·I·X` with `X` the motion transform from outer to inner coordinates.
pub(crate) fn transform_inertia(pose: &Isometry3<f64>, inner: &Inertia) -> Inertia {
    let r_t = pose.rotation.to_rotation_matrix().matrix().transpose();
    let p = pose.translation.vector.cross_matrix();
    let mut x = Matrix6::zeros();
    x.fixed_view_mut::<3, 3>(0, 0).copy_from(&r_t);
    x.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-r_t * p));
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(&r_t);
    x.transpose() * inner * x
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn inertia_gives_the_momentum_of_a_point_mass() {
        // A 2 kg point at (0, 1, 0) spinning at 3 rad/s about z: p = m·ω×c, L = c × p.
        let i = inertia(2.0, &Vector3::new(0.0, 1.0, 0.0), &Matrix3::zeros());
        let h = i * join(Vector3::new(0.0, 0.0, 3.0), Vector3::zeros());
        let (n, l) = split(&h);
        assert!((l - Vector3::new(-6.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((n - Vector3::new(0.0, 0.0, 6.0)).norm() < 1e-12);
    }

    #[test]
    fn transformed_inertia_equals_the_inertia_built_in_the_outer_frame() {
        let inner_com = Vector3::new(0.1, -0.2, 0.3);
        let inner_rot = Matrix3::new(0.02, 0.001, 0.0, 0.001, 0.03, 0.002, 0.0, 0.002, 0.04);
        let pose = Isometry3::from_parts(
            Translation3::new(0.5, 0.4, -0.3),
            UnitQuaternion::from_euler_angles(0.3, -0.7, 1.1),
        );
        let r = pose.rotation.to_rotation_matrix();
        let outer = inertia(
            1.5,
            &(pose * nalgebra::Point3::from(inner_com)).coords,
            &(r.matrix() * inner_rot * r.matrix().transpose()),
        );
        let moved = transform_inertia(&pose, &inertia(1.5, &inner_com, &inner_rot));
        assert!((outer - moved).amax() < 1e-12, "{outer} vs {moved}");
    }
}
