//! Models whose number of joints is known only at run time (an arm from a configuration file):
//! the [`ArmModel`] trait, its implementation for the fixed-size closed-form models, and the
//! block-diagonal composition of independent models.

use std::fmt::Debug;
use std::sync::Arc;

use nalgebra::{DMatrix, DVector, SVector};

use super::{Planar2, RigidBodyModel, SingleJoint};

/// Everything the observer and the inverse-dynamics law need of a model at one state.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmTerms {
    /// Total inertia `M(q) + B`, kg·m².
    pub total_inertia: DMatrix<f64>,
    /// `C(q,q̇)·q̇`, N·m (the controller's feed-forward).
    pub coriolis_qd_nm: DVector<f64>,
    /// `C(q,q̇)ᵀ·q̇`, N·m (the observer's input).
    pub coriolis_transpose_qd_nm: DVector<f64>,
    /// Gravity torque `g(q)`, N·m.
    pub gravity_nm: DVector<f64>,
}

/// A rigid-body model of `dof()` joints, sized at run time. Vectors are indexed by joint in
/// the model's order; every argument has `dof()` entries.
pub trait ArmModel: Debug + Send + Sync {
    /// Number of joints.
    fn dof(&self) -> usize;

    /// Link-side inertia matrix `M(q)`, kg·m² (without the rotor inertia).
    fn mass_matrix(&self, q_rad: &DVector<f64>) -> DMatrix<f64>;

    /// `C(q,q̇)·q̇` in N·m.
    fn coriolis_qd_nm(&self, q_rad: &DVector<f64>, qd_rad_s: &DVector<f64>) -> DVector<f64>;

    /// `C(q,q̇)ᵀ·q̇` in N·m, with `C` in the Christoffel form (`Ṁ = C + Cᵀ`).
    fn coriolis_transpose_qd_nm(
        &self,
        q_rad: &DVector<f64>,
        qd_rad_s: &DVector<f64>,
    ) -> DVector<f64>;

    /// Gravity torque `g(q)`, N·m.
    fn gravity_nm(&self, q_rad: &DVector<f64>) -> DVector<f64>;

    /// Reflected rotor inertias `B = diag(N²·J_m)`, kg·m².
    fn rotor_inertia(&self) -> DVector<f64>;

    /// All terms at one state (models that share work between them override this).
    fn terms(&self, q_rad: &DVector<f64>, qd_rad_s: &DVector<f64>) -> ArmTerms {
        ArmTerms {
            total_inertia: self.mass_matrix(q_rad) + DMatrix::from_diagonal(&self.rotor_inertia()),
            coriolis_qd_nm: self.coriolis_qd_nm(q_rad, qd_rad_s),
            coriolis_transpose_qd_nm: self.coriolis_transpose_qd_nm(q_rad, qd_rad_s),
            gravity_nm: self.gravity_nm(q_rad),
        }
    }
}

fn fixed<const N: usize>(v: &DVector<f64>) -> SVector<f64, N> {
    SVector::from_iterator(v.iter().copied())
}

fn dynamic<const N: usize>(v: SVector<f64, N>) -> DVector<f64> {
    DVector::from_iterator(N, v.iter().copied())
}

macro_rules! arm_model_for_fixed {
    ($model:ty, $n:literal) => {
        impl ArmModel for $model {
            fn dof(&self) -> usize {
                $n
            }
            fn mass_matrix(&self, q_rad: &DVector<f64>) -> DMatrix<f64> {
                let m = RigidBodyModel::<$n>::mass_matrix(self, &fixed(q_rad));
                DMatrix::from_iterator($n, $n, m.iter().copied())
            }
            fn coriolis_qd_nm(
                &self,
                q_rad: &DVector<f64>,
                qd_rad_s: &DVector<f64>,
            ) -> DVector<f64> {
                let qd = fixed::<$n>(qd_rad_s);
                dynamic(RigidBodyModel::<$n>::coriolis_matrix(self, &fixed(q_rad), &qd) * qd)
            }
            fn coriolis_transpose_qd_nm(
                &self,
                q_rad: &DVector<f64>,
                qd_rad_s: &DVector<f64>,
            ) -> DVector<f64> {
                dynamic(RigidBodyModel::<$n>::coriolis_transpose_qd_nm(
                    self,
                    &fixed(q_rad),
                    &fixed(qd_rad_s),
                ))
            }
            fn gravity_nm(&self, q_rad: &DVector<f64>) -> DVector<f64> {
                dynamic(RigidBodyModel::<$n>::gravity_nm(self, &fixed(q_rad)))
            }
            fn rotor_inertia(&self) -> DVector<f64> {
                dynamic(RigidBodyModel::<$n>::rotor_inertia(self))
            }
        }
    };
}

arm_model_for_fixed!(SingleJoint, 1);
arm_model_for_fixed!(Planar2, 2);

/// Independent models side by side: the joints of block `k` follow those of block `k − 1`, and
/// no block's motion acts on another's (several single joints on one bus, each its own rig).
#[derive(Debug)]
pub struct BlockDiagonal {
    blocks: Vec<Box<dyn ArmModel>>,
}

impl BlockDiagonal {
    /// The models in joint order.
    pub fn new(blocks: Vec<Box<dyn ArmModel>>) -> Self {
        BlockDiagonal { blocks }
    }

    /// Applies `f` to each block's slices of `q` and `qd` and stacks the results.
    fn stack(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        f: impl Fn(&dyn ArmModel, &DVector<f64>, &DVector<f64>) -> DVector<f64>,
    ) -> DVector<f64> {
        let mut out = DVector::zeros(self.dof());
        let mut at = 0;
        for b in &self.blocks {
            let n = b.dof();
            let (qb, qdb) = (q.rows(at, n).into_owned(), qd.rows(at, n).into_owned());
            out.rows_mut(at, n).copy_from(&f(b.as_ref(), &qb, &qdb));
            at += n;
        }
        out
    }
}

impl ArmModel for BlockDiagonal {
    fn dof(&self) -> usize {
        self.blocks.iter().map(|b| b.dof()).sum()
    }

    fn mass_matrix(&self, q_rad: &DVector<f64>) -> DMatrix<f64> {
        let mut m = DMatrix::zeros(self.dof(), self.dof());
        let mut at = 0;
        for b in &self.blocks {
            let n = b.dof();
            m.view_mut((at, at), (n, n))
                .copy_from(&b.mass_matrix(&q_rad.rows(at, n).into_owned()));
            at += n;
        }
        m
    }

    fn coriolis_qd_nm(&self, q_rad: &DVector<f64>, qd_rad_s: &DVector<f64>) -> DVector<f64> {
        self.stack(q_rad, qd_rad_s, |b, q, qd| b.coriolis_qd_nm(q, qd))
    }

    fn coriolis_transpose_qd_nm(
        &self,
        q_rad: &DVector<f64>,
        qd_rad_s: &DVector<f64>,
    ) -> DVector<f64> {
        self.stack(q_rad, qd_rad_s, |b, q, qd| {
            b.coriolis_transpose_qd_nm(q, qd)
        })
    }

    fn gravity_nm(&self, q_rad: &DVector<f64>) -> DVector<f64> {
        self.stack(q_rad, q_rad, |b, q, _| b.gravity_nm(q))
    }

    fn rotor_inertia(&self) -> DVector<f64> {
        let zeros = DVector::zeros(self.dof());
        self.stack(&zeros, &zeros, |b, _, _| b.rotor_inertia())
    }
}

/// An arm seen as independent joints, what per-joint controllers and observers assume: each
/// joint keeps its own inertia `M_ii(q)` and gravity `g_i(q)`, and knows nothing of the
/// others (no off-diagonal inertia, no Coriolis or centrifugal torque).
#[derive(Debug)]
pub struct Decoupled(pub Arc<dyn ArmModel>);

impl ArmModel for Decoupled {
    fn dof(&self) -> usize {
        self.0.dof()
    }

    fn mass_matrix(&self, q_rad: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::from_diagonal(&self.0.mass_matrix(q_rad).diagonal())
    }

    fn coriolis_qd_nm(&self, q_rad: &DVector<f64>, _qd_rad_s: &DVector<f64>) -> DVector<f64> {
        DVector::zeros(q_rad.len())
    }

    fn coriolis_transpose_qd_nm(
        &self,
        q_rad: &DVector<f64>,
        _qd_rad_s: &DVector<f64>,
    ) -> DVector<f64> {
        DVector::zeros(q_rad.len())
    }

    fn gravity_nm(&self, q_rad: &DVector<f64>) -> DVector<f64> {
        self.0.gravity_nm(q_rad)
    }

    fn rotor_inertia(&self) -> DVector<f64> {
        self.0.rotor_inertia()
    }
}
