//! Arm models from URDF: the links' inertials and the joints' origins and axes, parsed with
//! `urdf-rs`, turned into a kinematic tree for the recursive algorithms.
//!
//! - Revolute and continuous joints that the arm lists move; every other joint (fixed, or a
//!   movable joint the arm does not list) is held at its zero and its child link is welded to
//!   the parent body, inertia and all. A listed prismatic, planar, floating or spherical joint
//!   is refused.
//! - The model's joint order is the order of the list, whatever the order in the file.
//! - Gravity is a vector in the root link's frame (ROS convention: `[0, 0, −9.81]`).
//! - The rotor inertias `B` are not in URDF: they come with the arm's joint configuration.
//! - A URDF has at most [`MAX_URDF_JOINTS`] joints, and its links form one tree (one root, one
//!   parent joint per link); the tree is walked on a stack of its own, so a deep chain cannot
//!   overflow the caller's.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::arm::{ArmModel, ArmTerms};
use crate::small_file::{SmallFileError, read_small_file};
use crate::tree::spatial::{Inertia, inertia, transform_inertia};
use crate::tree::{Body, KinematicTree};

/// Why a URDF arm cannot be built; the message names the file's element or value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum UrdfError {
    /// The file could not be read (or is not a regular file of at most [`MAX_URDF_BYTES`]).
    #[error("cannot read URDF {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        #[source]
        source: SmallFileError,
    },
    /// The XML is not a URDF robot.
    #[error("not a valid URDF: {0}")]
    Parse(#[source] urdf_rs::UrdfError),
    /// A listed joint is not in the file.
    #[error("joint `{0}` is not in the URDF (it has: {1})")]
    UnknownJoint(String, String),
    /// A joint is listed twice.
    #[error("joint `{0}` is listed twice")]
    DuplicateJoint(String),
    /// A listed joint is not revolute or continuous.
    #[error("joint `{name}` is {kind}: only revolute and continuous joints can be arm joints")]
    UnsupportedJoint {
        /// The joint.
        name: String,
        /// Its URDF type.
        kind: String,
    },
    /// The links do not form one tree.
    #[error("the URDF's links do not form one tree: {0}")]
    NotATree(String),
    /// A number is not usable (negative mass, zero axis, not finite).
    #[error("{what} is {value}: {why}")]
    BadValue {
        /// Which element and attribute.
        what: String,
        /// The value.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
    /// The rotor inertias do not match the joints.
    #[error("{given} rotor inertias for {joints} joints")]
    RotorCount {
        /// How many were given.
        given: usize,
        /// How many joints.
        joints: usize,
    },
    /// No joint moves.
    #[error("the arm has no joints: list at least one revolute or continuous joint")]
    NoJoints,
    /// The URDF has more joints or links than an arm model may have.
    #[error("the URDF has {count} {what}, more than the {limit} an arm model may have")]
    TooLarge {
        /// `joints` or `links`.
        what: &'static str,
        /// How many it has.
        count: usize,
        /// How many it may have.
        limit: usize,
    },
}

/// Joints a URDF may have, at most, fixed ones included (its links: one more). A humanoid's
/// URDF has about a hundred; the cap bounds the work and memory of building a model (its mass
/// matrix grows with the square of the joints).
pub const MAX_URDF_JOINTS: usize = 1000;

/// Size of a URDF file, at most, bytes: room for [`MAX_URDF_JOINTS`] joints and their links
/// with visuals and collisions.
pub const MAX_URDF_BYTES: u64 = 8 << 20;

/// An arm whose rigid-body model comes from URDF.
///
/// ```
/// use canjoint_dynamics::{ArmModel, UrdfArm};
/// use nalgebra::DVector;
///
/// let urdf = r#"<robot name="pendulum">
///   <link name="base"/>
///   <link name="rod">
///     <inertial><origin xyz="0.5 0 0"/><mass value="2"/>
///       <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
///   </link>
///   <joint name="hinge" type="continuous">
///     <parent link="base"/><child link="rod"/><axis xyz="0 -1 0"/>
///   </joint>
/// </robot>"#;
/// let arm = UrdfArm::from_urdf_str(urdf, &["hinge"], &[0.1], [0.0, 0.0, -9.81]).unwrap();
/// let q = DVector::from_element(1, 0.0);
/// // A 2 kg point 0.5 m out, level: M = m·l², and lifting it (q > 0) takes m·g·l.
/// assert!((arm.mass_matrix(&q)[(0, 0)] - 0.5).abs() < 1e-12);
/// assert!((arm.gravity_nm(&q)[0] - 2.0 * 9.81 * 0.5).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfArm {
    tree: KinematicTree,
    names: Vec<String>,
    /// `order[k]`: the tree body of the model's joint `k`.
    order: Vec<usize>,
    rotor_inertia_kg_m2: DVector<f64>,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia, UrdfError> {
    let i = &link.inertial;
    let bad = |attr: &str, value: f64, why| UrdfError::BadValue {
        what: format!("link `{}` inertial {attr}", link.name),
        value,
        why,
    };
    let mass_kg = i.mass.value;
    if !(mass_kg.is_finite() && mass_kg >= 0.0) {
        return Err(bad("mass", mass_kg, "must be a finite number >= 0"));
    }
    let t = &i.inertia;
    for (attr, v) in [
        ("ixx", t.ixx),
        ("ixy", t.ixy),
        ("ixz", t.ixz),
        ("iyy", t.iyy),
        ("iyz", t.iyz),
        ("izz", t.izz),
    ] {
        if !v.is_finite() {
            return Err(bad(attr, v, "must be finite"));
        }
    }
    for (attr, v) in [("ixx", t.ixx), ("iyy", t.iyy), ("izz", t.izz)] {
        if v < 0.0 {
            return Err(bad(attr, v, "must be >= 0"));
        }
    }
    let rot = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    Ok(transform_inertia(
        &pose(&i.origin),
        &inertia(mass_kg, &Vector3::zeros(), &rot),
    ))
}

/// A link still to be added to the tree: reached from `parent` (its body, `None`: the base) at
/// `at` in that body's frame, through `joint` (`None` for the root link).
struct Pending<'a> {
    link: &'a urdf_rs::Link,
    joint: Option<&'a urdf_rs::Joint>,
    parent: Option<usize>,
    at: Isometry3<f64>,
}

/// Walks the tree from the root, making a body of every listed joint and welding the rest.
struct Builder<'a> {
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    children: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
    listed: HashMap<&'a str, usize>,
    bodies: Vec<Body>,
    /// The tree body of each listed joint.
    body_of: Vec<Option<usize>>,
}

impl<'a> Builder<'a> {
    fn link(&self, name: &str) -> Result<&'a urdf_rs::Link, UrdfError> {
        self.links
            .get(name)
            .copied()
            .ok_or_else(|| UrdfError::NotATree(format!("joint child link `{name}` is missing")))
    }

    /// Adds `root` and everything below it, depth first with the joints in the file's order,
    /// on a stack of its own (a URDF's depth does not reach the call stack). Every link has
    /// one parent joint at most (checked before), so each is reached once.
    fn walk(&mut self, root: &'a urdf_rs::Link) -> Result<(), UrdfError> {
        let mut stack = vec![Pending {
            link: root,
            joint: None,
            parent: None,
            at: Isometry3::identity(),
        }];
        while let Some(Pending {
            link,
            joint,
            parent,
            at,
        }) = stack.pop()
        {
            let (body, at) = match joint {
                Some(joint) => self.place(joint, parent, at)?,
                None => (parent, at),
            };
            if let Some(b) = body {
                let welded = transform_inertia(&at, &link_inertia(link)?);
                self.bodies[b].inertia += welded;
            }
            let below = self
                .children
                .get(link.name.as_str())
                .map_or(&[][..], Vec::as_slice);
            // Reversed onto the stack, so that the first joint is walked first.
            for &joint in below.iter().rev() {
                stack.push(Pending {
                    link: self.link(&joint.child.link)?,
                    joint: Some(joint),
                    parent: body,
                    at,
                });
            }
        }
        Ok(())
    }

    /// The body that `joint`'s child link belongs to, and the link's pose in its frame: a new
    /// body for a listed joint, else `parent` (welded) at the joint's pose.
    fn place(
        &mut self,
        joint: &urdf_rs::Joint,
        parent: Option<usize>,
        at: Isometry3<f64>,
    ) -> Result<(Option<usize>, Isometry3<f64>), UrdfError> {
        let origin = at * pose(&joint.origin);
        let Some(&k) = self.listed.get(joint.name.as_str()) else {
            return Ok((parent, origin));
        };
        let axis = Vector3::from(joint.axis.xyz.0);
        if !(axis.iter().all(|a| a.is_finite()) && axis.norm() > 1e-9) {
            return Err(UrdfError::BadValue {
                what: format!("joint `{}` axis norm", joint.name),
                value: axis.norm(),
                why: "must be a finite non-zero vector",
            });
        }
        self.bodies.push(Body {
            parent,
            origin,
            axis: Unit::new_normalize(axis),
            inertia: Inertia::zeros(),
        });
        self.body_of[k] = Some(self.bodies.len() - 1);
        Ok((Some(self.bodies.len() - 1), Isometry3::identity()))
    }
}

/// Checks the size of `robot` and that its links form one tree; the root link.
fn root_of(robot: &urdf_rs::Robot) -> Result<&urdf_rs::Link, UrdfError> {
    for (what, count) in [("joints", robot.joints.len()), ("links", robot.links.len())] {
        let limit = MAX_URDF_JOINTS + usize::from(what == "links");
        if count > limit {
            return Err(UrdfError::TooLarge { what, count, limit });
        }
    }
    let mut parent_joint: HashMap<&str, &str> = HashMap::new();
    for j in &robot.joints {
        if let Some(first) = parent_joint.insert(j.child.link.as_str(), j.name.as_str()) {
            return Err(UrdfError::NotATree(format!(
                "link `{}` is the child of two joints, `{first}` and `{}`",
                j.child.link, j.name
            )));
        }
    }
    let roots: Vec<&urdf_rs::Link> = robot
        .links
        .iter()
        .filter(|l| !parent_joint.contains_key(l.name.as_str()))
        .collect();
    match roots.as_slice() {
        [root] => Ok(root),
        _ => {
            let names: Vec<&str> = roots.iter().map(|l| l.name.as_str()).collect();
            Err(UrdfError::NotATree(format!(
                "{} root links ({})",
                roots.len(),
                names.join(", ")
            )))
        }
    }
}

impl UrdfArm {
    /// The arm in the URDF file at `path`, a regular file of at most [`MAX_URDF_BYTES`]; see
    /// [`from_urdf_str`](Self::from_urdf_str).
    pub fn from_urdf_file(
        path: &Path,
        joints: &[&str],
        rotor_inertia_kg_m2: &[f64],
        gravity_m_s2: [f64; 3],
    ) -> Result<Self, UrdfError> {
        let text = read_small_file(path, MAX_URDF_BYTES).map_err(|source| UrdfError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_urdf_str(&text, joints, rotor_inertia_kg_m2, gravity_m_s2)
    }

    /// The arm whose joints are `joints` (in this order), with one rotor inertia per joint
    /// (`N²·J_m`, link side, kg·m²) and gravity in the root frame.
    pub fn from_urdf_str(
        urdf: &str,
        joints: &[&str],
        rotor_inertia_kg_m2: &[f64],
        gravity_m_s2: [f64; 3],
    ) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(UrdfError::Parse)?;
        if joints.is_empty() {
            return Err(UrdfError::NoJoints);
        }
        if rotor_inertia_kg_m2.len() != joints.len() {
            return Err(UrdfError::RotorCount {
                given: rotor_inertia_kg_m2.len(),
                joints: joints.len(),
            });
        }
        for (k, b) in rotor_inertia_kg_m2.iter().enumerate() {
            if !(b.is_finite() && *b >= 0.0) {
                return Err(UrdfError::BadValue {
                    what: format!("rotor inertia of joint `{}`", joints[k]),
                    value: *b,
                    why: "must be a finite number >= 0 kg·m²",
                });
            }
        }
        for g in gravity_m_s2 {
            if !g.is_finite() {
                return Err(UrdfError::BadValue {
                    what: "gravity".into(),
                    value: g,
                    why: "must be finite",
                });
            }
        }
        let mut listed = HashMap::new();
        for (k, name) in joints.iter().enumerate() {
            let joint = robot
                .joints
                .iter()
                .find(|j| j.name == *name)
                .ok_or_else(|| {
                    let names: Vec<_> = robot.joints.iter().map(|j| j.name.as_str()).collect();
                    UrdfError::UnknownJoint(name.to_string(), names.join(", "))
                })?;
            use urdf_rs::JointType::{Continuous, Revolute};
            if !matches!(joint.joint_type, Revolute | Continuous) {
                return Err(UrdfError::UnsupportedJoint {
                    name: name.to_string(),
                    kind: format!("{:?}", joint.joint_type).to_lowercase(),
                });
            }
            if listed.insert(joint.name.as_str(), k).is_some() {
                return Err(UrdfError::DuplicateJoint(name.to_string()));
            }
        }
        let root = root_of(&robot)?;
        let mut links = HashMap::new();
        for l in &robot.links {
            if links.insert(l.name.as_str(), l).is_some() {
                return Err(UrdfError::NotATree(format!(
                    "link `{}` is defined twice",
                    l.name
                )));
            }
        }
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        let mut builder = Builder {
            links,
            children,
            listed,
            bodies: Vec::new(),
            body_of: vec![None; joints.len()],
        };
        builder.walk(root)?;
        let order = builder
            .body_of
            .iter()
            .enumerate()
            .map(|(k, b)| {
                b.ok_or_else(|| {
                    UrdfError::NotATree(format!(
                        "joint `{}` is not reached from the root",
                        joints[k]
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(UrdfArm {
            tree: KinematicTree {
                bodies: builder.bodies,
                gravity_m_s2: Vector3::from(gravity_m_s2),
            },
            names: joints.iter().map(|s| s.to_string()).collect(),
            order,
            rotor_inertia_kg_m2: DVector::from_column_slice(rotor_inertia_kg_m2),
        })
    }

    /// The joint names, in the model's order.
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }

    /// Adds a point mass of `mass_kg` at `at_m` in the frame of `joint`'s child link (a payload
    /// at the end effector: the link that the last joint moves).
    pub fn add_point_mass(
        &mut self,
        joint: &str,
        mass_kg: f64,
        at_m: [f64; 3],
    ) -> Result<(), UrdfError> {
        let k = self
            .names
            .iter()
            .position(|n| n == joint)
            .ok_or_else(|| UrdfError::UnknownJoint(joint.to_string(), self.names.join(", ")))?;
        if !(mass_kg.is_finite() && mass_kg >= 0.0) || at_m.iter().any(|x| !x.is_finite()) {
            return Err(UrdfError::BadValue {
                what: format!("point mass on `{joint}`"),
                value: mass_kg,
                why: "needs a finite mass >= 0 kg at a finite position",
            });
        }
        self.tree.bodies[self.order[k]].inertia +=
            inertia(mass_kg, &Vector3::from(at_m), &Matrix3::zeros());
        Ok(())
    }

    fn in_tree_order(&self, v: &DVector<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(v.len());
        for (k, &b) in self.order.iter().enumerate() {
            out[b] = v[k];
        }
        out
    }

    fn in_model_order(&self, v: DVector<f64>) -> DVector<f64> {
        DVector::from_fn(v.len(), |k, _| v[self.order[k]])
    }

    fn matrix_in_model_order(&self, m: DMatrix<f64>) -> DMatrix<f64> {
        let n = self.order.len();
        DMatrix::from_fn(n, n, |i, j| m[(self.order[i], self.order[j])])
    }
}

impl ArmModel for UrdfArm {
    fn dof(&self) -> usize {
        self.order.len()
    }

    fn mass_matrix(&self, q_rad: &DVector<f64>) -> DMatrix<f64> {
        self.matrix_in_model_order(self.tree.mass_matrix(&self.in_tree_order(q_rad)))
    }

    fn coriolis_qd_nm(&self, q_rad: &DVector<f64>, qd_rad_s: &DVector<f64>) -> DVector<f64> {
        self.in_model_order(
            self.tree
                .coriolis_qd_nm(&self.in_tree_order(q_rad), &self.in_tree_order(qd_rad_s)),
        )
    }

    fn coriolis_transpose_qd_nm(
        &self,
        q_rad: &DVector<f64>,
        qd_rad_s: &DVector<f64>,
    ) -> DVector<f64> {
        self.in_model_order(
            self.tree.coriolis_transpose_qd_nm(
                &self.in_tree_order(q_rad),
                &self.in_tree_order(qd_rad_s),
            ),
        )
    }

    fn gravity_nm(&self, q_rad: &DVector<f64>) -> DVector<f64> {
        self.in_model_order(self.tree.gravity_nm(&self.in_tree_order(q_rad)))
    }

    fn rotor_inertia(&self) -> DVector<f64> {
        self.rotor_inertia_kg_m2.clone()
    }

    fn terms(&self, q_rad: &DVector<f64>, qd_rad_s: &DVector<f64>) -> ArmTerms {
        let (m, c_qd, ct_qd, g) = self
            .tree
            .all(&self.in_tree_order(q_rad), &self.in_tree_order(qd_rad_s));
        ArmTerms {
            total_inertia: self.matrix_in_model_order(m)
                + DMatrix::from_diagonal(&self.rotor_inertia_kg_m2),
            coriolis_qd_nm: self.in_model_order(c_qd),
            coriolis_transpose_qd_nm: self.in_model_order(ct_qd),
            gravity_nm: self.in_model_order(g),
        }
    }
}
