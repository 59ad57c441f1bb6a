//! ROS 2 without ROS: the messages and conventions that make a Zenoh publication look like a
//! ROS 2 topic to nodes on `rmw_zenoh_cpp`.
//!
//! - **Keys.** A topic is the key `<domain>/<topic without its leading slash>/<DDS type
//!   name>/<type hash>`; a ROS subscriber listens on exactly that key, so the type name and
//!   its RIHS01 hash (ROS 2's hash of the type description) must match byte for byte.
//! - **Payload.** CDR, little-endian: the encapsulation header `00 01 00 00`, then the fields,
//!   each aligned to its size from the end of the header (the `cdr-encoding` crate).
//! - **Attachment.** Each sample carries the publisher's sequence number (from 1), the source
//!   time in ns since the UNIX epoch and a 16-byte publisher id, in Zenoh's own serialisation
//!   (33 bytes); a ROS subscriber drops a sample without one.
//! - **Graph.** Liveliness tokens under `@ros2_lv/…` make the node and its endpoints show in
//!   `ros2 node list` and `ros2 topic info`; data flows without them.
//!
//! ```
//! use canjoint_zenoh::ros2::{JointStateMsg, cdr_encode, cdr_decode};
//!
//! let msg = JointStateMsg::new(1, 2, vec!["j1".into()], vec![1.0], vec![], vec![]);
//! let bytes = cdr_encode(&msg).unwrap();
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
//! assert_eq!(bytes.len(), 52);
//! assert_eq!(cdr_decode::<JointStateMsg>(&bytes).unwrap(), msg);
//! ```

use std::time::Duration;

use canjoint_gateway::server::Snapshot;
use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::keys::joint_name;

/// `sensor_msgs/msg/JointState` in DDS naming.
pub const JOINT_STATE_TYPE: &str = "sensor_msgs::msg::dds_::JointState_";
/// RIHS01 hash of `sensor_msgs/msg/JointState` (the same in every ROS 2 release since Iron).
pub const JOINT_STATE_HASH: &str =
    "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e";
/// `std_msgs/msg/Float64MultiArray` in DDS naming.
pub const FLOAT64_MULTI_ARRAY_TYPE: &str = "std_msgs::msg::dds_::Float64MultiArray_";
/// RIHS01 hash of `std_msgs/msg/Float64MultiArray`.
pub const FLOAT64_MULTI_ARRAY_HASH: &str =
    "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f";

/// The QoS of our endpoints in a liveliness token: reliable, volatile, keep last 10.
const QOS: &str = "1:2:1,10:,:,:,,";

/// CDR encapsulation: little-endian plain CDR, no options.
const ENCAPSULATION: [u8; 4] = [0, 1, 0, 0];

/// Why a CDR payload could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// The message could not be written as CDR.
    #[error("CDR: {0}")]
    Encode(#[source] cdr_encoding::Error),
    /// The payload's body is not the message.
    #[error("CDR: {0}")]
    Decode(#[source] cdr_encoding::Error),
    /// The payload is CDR of another kind than little-endian plain CDR.
    #[error(
        "CDR: encapsulation {first:02x} {second:02x}: only little-endian plain CDR (00 01) is read"
    )]
    Encapsulation {
        /// The encapsulation header's first byte.
        first: u8,
        /// Its second byte.
        second: u8,
    },
    /// The payload is shorter than the encapsulation header.
    #[error("CDR: {length_bytes} bytes: shorter than the encapsulation header")]
    Short {
        /// The payload's length, bytes.
        length_bytes: usize,
    },
}

/// A ROS 2 topic name that is not absolute, or has characters a topic cannot have.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("ROS 2 topic `{0}`: expected an absolute name of letters, digits and `_` between `/`")]
pub struct TopicNameError(pub String);

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// The frame.
    pub frame_id: String,
}

/// `sensor_msgs/msg/JointState`: names, positions (rad), velocities (rad/s), efforts (N·m).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointStateMsg {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions, rad.
    pub position: Vec<f64>,
    /// Velocities, rad/s.
    pub velocity: Vec<f64>,
    /// Efforts, N·m.
    pub effort: Vec<f64>,
}

impl JointStateMsg {
    /// Every joint of `snapshot` (named `node<N>`, motor torque as effort), stamped `unix`
    /// (time since the Unix epoch).
    pub fn of(snapshot: &Snapshot, unix: Duration) -> Self {
        let joints = &snapshot.joints;
        JointStateMsg::new(
            i32::try_from(unix.as_secs()).unwrap_or(i32::MAX),
            unix.subsec_nanos(),
            joints.iter().map(|j| joint_name(j.node)).collect(),
            joints.iter().map(|j| j.q_rad).collect(),
            joints.iter().map(|j| j.qd_rad_s).collect(),
            joints.iter().map(|j| j.tau_m_nm).collect(),
        )
    }

    /// The external torques of every joint of `snapshot` as efforts (N·m, NaN where a joint
    /// has no friction model to estimate it with), no positions or velocities, stamped
    /// `unix`: what the `external_torque` topic carries.
    pub fn external_torques(snapshot: &Snapshot, unix: Duration) -> Self {
        let joints = &snapshot.joints;
        JointStateMsg::new(
            i32::try_from(unix.as_secs()).unwrap_or(i32::MAX),
            unix.subsec_nanos(),
            joints.iter().map(|j| joint_name(j.node)).collect(),
            Vec::new(),
            Vec::new(),
            joints
                .iter()
                .map(|j| j.external_torque_nm.unwrap_or(f64::NAN))
                .collect(),
        )
    }

    /// A message stamped `sec`.`nanosec` with no frame.
    pub fn new(
        sec: i32,
        nanosec: u32,
        name: Vec<String>,
        position: Vec<f64>,
        velocity: Vec<f64>,
        effort: Vec<f64>,
    ) -> Self {
        JointStateMsg {
            header: Header {
                stamp: Time { sec, nanosec },
                frame_id: String::new(),
            },
            name,
            position,
            velocity,
            effort,
        }
    }
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Label.
    pub label: String,
    /// Size.
    pub size: u32,
    /// Stride.
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// Dimensions.
    pub dim: Vec<MultiArrayDimension>,
    /// Offset of the first element.
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`: the command topics carry one value per joint.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// Layout (ignored by the gateway past `data_offset`).
    pub layout: MultiArrayLayout,
    /// Values.
    pub data: Vec<f64>,
}

/// A message as a CDR payload, with its encapsulation header.
pub fn cdr_encode<T: Serialize>(message: &T) -> Result<Vec<u8>, CdrError> {
    let body =
        cdr_encoding::to_vec::<T, byteorder::LittleEndian>(message).map_err(CdrError::Encode)?;
    let mut bytes = Vec::with_capacity(ENCAPSULATION.len() + body.len());
    bytes.extend_from_slice(&ENCAPSULATION);
    bytes.extend_from_slice(&body);
    Ok(bytes)
}

/// A CDR payload (little-endian plain CDR only) as a message.
pub fn cdr_decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    match bytes {
        [0, 1, _, _, body @ ..] => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body)
            .map(|(message, _)| message)
            .map_err(CdrError::Decode),
        [first, second, ..] => Err(CdrError::Encapsulation {
            first: *first,
            second: *second,
        }),
        _ => Err(CdrError::Short {
            length_bytes: bytes.len(),
        }),
    }
}

/// What a ROS 2 command topic's `Float64MultiArray` sets, one value per joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RosCommand {
    /// Link torques, N·m.
    Effort,
    /// Positions, rad.
    Position,
}

/// A ROS 2 topic over Zenoh: its data key and its liveliness token.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic {
    /// The data key.
    pub key: String,
    topic: String,
    type_name: &'static str,
    type_hash: &'static str,
}

impl Topic {
    /// The topic `name` (absolute, e.g. `/canjoint/joint_states`) of a type on `domain`.
    pub fn new(
        domain: u32,
        name: &str,
        type_name: &'static str,
        type_hash: &'static str,
    ) -> Result<Self, TopicNameError> {
        let stripped = name.trim_matches('/');
        if !name.starts_with('/')
            || stripped.is_empty()
            || stripped
                .split('/')
                .any(|c| c.is_empty() || !c.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        {
            return Err(TopicNameError(name.to_owned()));
        }
        Ok(Topic {
            key: format!("{domain}/{stripped}/{type_name}/{type_hash}"),
            topic: name.to_owned(),
            type_name,
            type_hash,
        })
    }

    /// The liveliness token of an endpoint (`MP` publisher or `MS` subscription) of the node
    /// `node_name` (namespace `/`) with ids `node_id` and `entity_id`, in the session `zid`.
    pub fn endpoint_token(
        &self,
        domain: u32,
        zid: &str,
        node_name: &str,
        node_id: u32,
        entity_id: u32,
        kind: &str,
    ) -> String {
        format!(
            "{}/{entity_id}/{kind}/%/%/{node_name}/{}/{}/{}/{QOS}",
            graph_prefix(domain, zid, node_id),
            mangle(&self.topic),
            mangle(self.type_name),
            self.type_hash,
        )
    }
}

/// The liveliness token of the node `node_name` (namespace `/`) with id `node_id`.
pub fn node_token(domain: u32, zid: &str, node_name: &str, node_id: u32) -> String {
    format!(
        "{}/{node_id}/NN/%/%/{node_name}",
        graph_prefix(domain, zid, node_id)
    )
}

fn graph_prefix(domain: u32, zid: &str, node_id: u32) -> String {
    format!("@ros2_lv/{domain}/{zid}/{node_id}")
}

/// Names in graph tokens have every `/` replaced by `%`.
fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The attachment of a sample: sequence number, source time (ns since the UNIX epoch) and
/// the publisher's 16-byte id, in Zenoh's serialisation.
pub fn attachment(sequence: i64, source_time_ns: i64, gid: [u8; 16]) -> Vec<u8> {
    zenoh_ext::z_serialize(&(sequence, source_time_ns, gid))
        .to_bytes()
        .into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_joint_state_is_the_golden_cdr() {
        // JointState{stamp 1 s 2 ns, frame "", name ["j1"], position [1.0]}, as rosbags writes it.
        let golden: [u8; 52] = [
            0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 3, 0, 0, 0,
            0x6a, 0x31, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f, 0, 0, 0, 0, 0, 0, 0, 0,
        ];
        let msg = JointStateMsg::new(1, 2, vec!["j1".into()], vec![1.0], vec![], vec![]);
        assert_eq!(cdr_encode(&msg).unwrap(), golden);
    }

    /// A snapshot of two joints, node 1 with an external torque estimate, node 2 without.
    fn two_joints() -> Snapshot {
        use canjoint_gateway::controller::Compensation;
        use canjoint_gateway::probe::ProbeSample;
        use canjoint_gateway::server::{CycleTiming, JointState, MotionState, Phase};
        let joint = |node, external_torque_nm| JointState {
            node,
            fresh: true,
            t_s: 1.0,
            q_rad: 0.5,
            qd_rad_s: 0.25,
            iq_measured_a: None,
            tau_m_nm: 3.0,
            reference: None,
            tau_cmd_nm: 3.0,
            torque_out_nm: 3.0,
            saturated: false,
            friction_est_nm: 2.5,
            friction_comp_nm: 2.5,
            friction_model_nm: None,
            compensation: Compensation::Observer,
            k_mu_per_s: 100.0,
            motion: MotionState {
                id: 1,
                kind: "hold",
                elapsed_s: 0.0,
                origin_rad: 0.0,
            },
            probe: ProbeSample::default(),
            external_torque_nm,
            collision_excess_nm: None,
            collision: None,
        };
        Snapshot {
            seq: 7,
            t_s: 1.0,
            phase: Phase::Running,
            joints: vec![joint(1, Some(-1.5)), joint(2, None)],
            timing: CycleTiming::default(),
            fault: None,
            missed: 0,
        }
    }

    #[test]
    fn the_external_torques_are_the_efforts_of_a_joint_state() {
        let msg = JointStateMsg::external_torques(&two_joints(), Duration::new(1, 2));
        assert_eq!(msg.name, ["node1", "node2"]);
        assert!(msg.position.is_empty() && msg.velocity.is_empty());
        assert_eq!(msg.effort[0], -1.5);
        assert!(msg.effort[1].is_nan(), "no friction model: no estimate");
        // The same CDR a JointState reader takes: the golden header, then the efforts last.
        let bytes = cdr_encode(&msg).unwrap();
        assert_eq!(&bytes[..12], &[0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
        assert_eq!(
            &bytes[bytes.len() - 16..bytes.len() - 8],
            &(-1.5f64).to_le_bytes()
        );
        let back: JointStateMsg = cdr_decode(&bytes).unwrap();
        assert_eq!((back.name, back.effort[0]), (msg.name, -1.5));
    }

    #[test]
    fn the_command_array_is_the_golden_cdr() {
        let golden: [u8; 36] = [
            0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xf8,
            0x3f, 0, 0, 0, 0, 0, 0, 0, 0xc0,
        ];
        let msg: Float64MultiArray = cdr_decode(&golden).unwrap();
        assert_eq!(msg.data, [1.5, -2.0]);
        assert_eq!(cdr_encode(&msg).unwrap(), golden);
    }

    #[test]
    fn other_encapsulations_are_refused_by_name() {
        let e = cdr_decode::<Float64MultiArray>(&[0, 0, 0, 0, 1]).unwrap_err();
        assert!(e.to_string().contains("00 00"), "{e}");
        assert!(cdr_decode::<Float64MultiArray>(&[0]).is_err());
        assert!(
            cdr_decode::<Float64MultiArray>(&[0, 1, 0, 0, 5]).is_err(),
            "truncated"
        );
    }

    #[test]
    fn the_attachment_is_the_golden_33_bytes() {
        let gid: [u8; 16] = std::array::from_fn(|i| i as u8);
        let bytes = attachment(1, 1_700_000_000_123_456_789, gid);
        let mut golden = vec![
            1, 0, 0, 0, 0, 0, 0, 0, 0x15, 0xcd, 0x85, 0x3d, 0xfe, 0x9c, 0x97, 0x17, 0x10,
        ];
        golden.extend(0..16u8);
        assert_eq!(bytes, golden);
    }

    #[test]
    fn keys_and_tokens_follow_rmw_zenoh() {
        let topic = Topic::new(
            0,
            "/canjoint/joint_states",
            JOINT_STATE_TYPE,
            JOINT_STATE_HASH,
        )
        .unwrap();
        assert_eq!(
            topic.key,
            "0/canjoint/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
        );
        assert_eq!(
            topic.endpoint_token(0, "ab12", "canjoint_gateway", 0, 1, "MP"),
            format!(
                "@ros2_lv/0/ab12/0/1/MP/%/%/canjoint_gateway/%canjoint%joint_states/sensor_msgs::msg::dds_::JointState_/{JOINT_STATE_HASH}/1:2:1,10:,:,:,,"
            )
        );
        assert_eq!(
            node_token(0, "ab12", "canjoint_gateway", 0),
            "@ros2_lv/0/ab12/0/0/NN/%/%/canjoint_gateway"
        );
        for bad in ["canjoint/x", "/", "/a//b", "/a b", "/a*"] {
            assert!(
                Topic::new(0, bad, JOINT_STATE_TYPE, JOINT_STATE_HASH).is_err(),
                "{bad}"
            );
        }
    }
}
