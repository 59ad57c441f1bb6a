//! A kinematic tree of rigid bodies joined by revolute joints, and the recursive algorithms
//! on it (Featherstone, *Rigid Body Dynamics Algorithms*, ch. 5–6), all in the base frame:
//!
//! - `M(q)` by the composite-rigid-body algorithm: `M_ij = S_iᵀ·Iᶜ_i·S_j` for `j` on the path
//!   from `i` to the base, with `Iᶜ_i` the inertia of the subtree of `i`;
//! - `C(q,q̇)·q̇` by the recursive Newton–Euler algorithm with `q̈ = 0` and no gravity;
//! - `g(q) = −S_iᵀ·Iᶜ_i·[0; g⃗]`, the subtree's weight seen by joint `i`;
//! - `C(q,q̇)ᵀ·q̇ = (v_i × S_i)ᵀ·H_i` with `H_i` the spatial momentum of the subtree of `i`:
//!   the joint momentum is `p_i = S_iᵀ·H_i`, the subtree's momentum changes only by the joint
//!   force and gravity, and the axis turns with `Ṡ_i = v_i × S_i`, so
//!   `ṗ_i = τ_i − g_i + (v_i × S_i)ᵀ·H_i` — the total-momentum observer's equation.

pub(crate) mod spatial;

use nalgebra::{DMatrix, DVector, Isometry3, Unit, UnitQuaternion, Vector3, Vector6};

use spatial::{Inertia, Motion, cross_force, cross_motion, revolute, transform_inertia};

/// One moving body and the revolute joint that carries it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Body {
    /// The body that carries this one's joint (`None`: the fixed base). Always an earlier index.
    pub parent: Option<usize>,
    /// Pose of the joint frame at `q = 0` in the parent body's frame.
    pub origin: Isometry3<f64>,
    /// Joint axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// The body's spatial inertia in its own (joint) frame.
    pub inertia: Inertia,
}

/// Bodies in an order where every parent comes before its children.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct KinematicTree {
    pub bodies: Vec<Body>,
    /// Gravity acceleration in the base frame, m/s².
    pub gravity_m_s2: Vector3<f64>,
}

/// The tree at one configuration, in base-frame coordinates.
struct Placed {
    /// Joint motion subspaces `S_i`.
    axes: Vec<Motion>,
    /// Body inertias.
    inertias: Vec<Inertia>,
    /// Subtree (composite) inertias.
    composite: Vec<Inertia>,
}

impl KinematicTree {
    fn place(&self, q_rad: &DVector<f64>) -> Placed {
        let n = self.bodies.len();
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(n);
        let (mut axes, mut inertias) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for (i, body) in self.bodies.iter().enumerate() {
            let parent = body.parent.map_or(Isometry3::identity(), |p| poses[p]);
            let joint = parent * body.origin;
            let pose = joint * UnitQuaternion::from_axis_angle(&body.axis, q_rad[i]);
            axes.push(revolute(
                &pose.translation.vector,
                &(pose.rotation * body.axis.into_inner()),
            ));
            inertias.push(transform_inertia(&pose, &body.inertia));
            poses.push(pose);
        }
        let mut composite = inertias.clone();
        for i in (0..n).rev() {
            if let Some(p) = self.bodies[i].parent {
                let child = composite[i];
                composite[p] += child;
            }
        }
        Placed {
            axes,
            inertias,
            composite,
        }
    }

    /// Body velocities `v_i = v_parent + S_i·q̇_i`.
    fn velocities(&self, placed: &Placed, qd_rad_s: &DVector<f64>) -> Vec<Motion> {
        let mut v: Vec<Motion> = Vec::with_capacity(self.bodies.len());
        for (i, body) in self.bodies.iter().enumerate() {
            let parent = body.parent.map_or(Motion::zeros(), |p| v[p]);
            v.push(parent + placed.axes[i] * qd_rad_s[i]);
        }
        v
    }

    /// Sums each body's `f_i` over its subtree, in place.
    fn accumulate(&self, f: &mut [Vector6<f64>]) {
        for i in (0..self.bodies.len()).rev() {
            if let Some(p) = self.bodies[i].parent {
                let child = f[i];
                f[p] += child;
            }
        }
    }

    fn mass_matrix_at(&self, placed: &Placed) -> DMatrix<f64> {
        let n = self.bodies.len();
        let mut m = DMatrix::zeros(n, n);
        for i in 0..n {
            let f = placed.composite[i] * placed.axes[i];
            let mut j = Some(i);
            while let Some(k) = j {
                let value = placed.axes[k].dot(&f);
                m[(i, k)] = value;
                m[(k, i)] = value;
                j = self.bodies[k].parent;
            }
        }
        m
    }

    fn gravity_at(&self, placed: &Placed) -> DVector<f64> {
        let a_g = Motion::new(
            0.0,
            0.0,
            0.0,
            self.gravity_m_s2.x,
            self.gravity_m_s2.y,
            self.gravity_m_s2.z,
        );
        DVector::from_fn(self.bodies.len(), |i, _| {
            -placed.axes[i].dot(&(placed.composite[i] * a_g))
        })
    }

    fn coriolis_qd_at(
        &self,
        placed: &Placed,
        v: &[Motion],
        qd_rad_s: &DVector<f64>,
    ) -> DVector<f64> {
        let n = self.bodies.len();
        let mut a: Vec<Motion> = Vec::with_capacity(n);
        let mut f = Vec::with_capacity(n);
        for (i, body) in self.bodies.iter().enumerate() {
            let parent = body.parent.map_or(Motion::zeros(), |p| a[p]);
            a.push(parent + cross_motion(&v[i], &placed.axes[i]) * qd_rad_s[i]);
            let inertia = &placed.inertias[i];
            f.push(inertia * a[i] + cross_force(&v[i], &(inertia * v[i])));
        }
        self.accumulate(&mut f);
        DVector::from_fn(n, |i, _| placed.axes[i].dot(&f[i]))
    }

    fn coriolis_transpose_qd_at(&self, placed: &Placed, v: &[Motion]) -> DVector<f64> {
        let mut h: Vec<Vector6<f64>> = (0..self.bodies.len())
            .map(|i| placed.inertias[i] * v[i])
            .collect();
        self.accumulate(&mut h);
        DVector::from_fn(self.bodies.len(), |i, _| {
            cross_motion(&v[i], &placed.axes[i]).dot(&h[i])
        })
    }

    pub fn mass_matrix(&self, q_rad: &DVector<f64>) -> DMatrix<f64> {
        self.mass_matrix_at(&self.place(q_rad))
    }

    pub fn gravity_nm(&self, q_rad: &DVector<f64>) -> DVector<f64> {
        self.gravity_at(&self.place(q_rad))
    }

    pub fn coriolis_qd_nm(&self, q_rad: &DVector<f64>, qd_rad_s: &DVector<f64>) -> DVector<f64> {
        let placed = self.place(q_rad);
        let v = self.velocities(&placed, qd_rad_s);
        self.coriolis_qd_at(&placed, &v, qd_rad_s)
    }

    pub fn coriolis_transpose_qd_nm(
        &self,
        q_rad: &DVector<f64>,
        qd_rad_s: &DVector<f64>,
    ) -> DVector<f64> {
        let placed = self.place(q_rad);
        let v = self.velocities(&placed, qd_rad_s);
        self.coriolis_transpose_qd_at(&placed, &v)
    }

    /// `M`, `C·q̇`, `Cᵀ·q̇` and `g` from one placement of the tree.
    pub fn all(
        &self,
        q_rad: &DVector<f64>,
        qd_rad_s: &DVector<f64>,
    ) -> (DMatrix<f64>, DVector<f64>, DVector<f64>, DVector<f64>) {
        let placed = self.place(q_rad);
        let v = self.velocities(&placed, qd_rad_s);
        (
            self.mass_matrix_at(&placed),
            self.coriolis_qd_at(&placed, &v, qd_rad_s),
            self.coriolis_transpose_qd_at(&placed, &v),
            self.gravity_at(&placed),
        )
    }
}
