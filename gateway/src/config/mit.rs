//! `[mit]`: the host's side of MIT-mode motors (CubeMars, T-Motor, Damiao): their wire ranges
//! and the CAN id they reply under.
//!
//! ```toml
//! [mit]
//! preset = "damiao-j4310"   # the motors' ranges (an arm joint may name its own)
//! torque_limit_nm = 10.0    # instead of the preset's torque range
//! reply_id = 0x11           # the master id the replies come under, or "motor"
//! ```

use canjoint_protocol::DriveProtocol;
use canjoint_protocol::mit::{MitRanges, ReplyId};
use serde::{Deserialize, Serialize};

use super::{ConfigError, GatewayConfig};
use crate::session::MitDialect;

/// `[mit]`: host-side MIT settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MitHostConfig {
    /// A range preset name (see `canjoint_protocol::mit::MitRanges::PRESET_NAMES`).
    pub preset: String,
    /// Overrides the preset's torque range ±T, N·m.
    pub torque_limit_nm: Option<f64>,
    /// Zero the motor position after entering motor mode.
    pub zero_on_start: bool,
    /// The CAN id the motors reply under: a master id (0, the Mini Cheetah firmware's and
    /// Damiao's default; a Damiao motor's MST_ID register), or `"motor"` for motors that reply
    /// under their own id. It tells replies from commands (another host's, or our own echoed).
    pub reply_id: ReplyId,
}

impl Default for MitHostConfig {
    /// The AK80-6 V2 ranges with the torque range widened to ±100 N·m: the reference bench
    /// joint reaches η·N·K_t·I_max = 90 N·m at the link.
    fn default() -> Self {
        MitHostConfig {
            preset: "ak80-6-v2".into(),
            torque_limit_nm: Some(100.0),
            zero_on_start: false,
            reply_id: ReplyId::default(),
        }
    }
}

impl GatewayConfig {
    /// The MIT ranges from `[mit]`.
    pub fn mit_ranges(&self) -> Result<MitRanges, ConfigError> {
        self.ranges_of_preset(&self.mit.preset, "mit.preset")
    }

    /// Node `node_id`'s MIT ranges: its arm joint's `mit_preset`, else `[mit] preset`, with
    /// `[mit] torque_limit_nm` if set.
    pub fn mit_ranges_of(&self, node_id: u8) -> Result<MitRanges, ConfigError> {
        let own = self.arm.as_ref().and_then(|arm| {
            let i = arm.joints.iter().position(|j| j.node == node_id)?;
            let preset = arm.joints[i].mit_preset.as_deref()?;
            Some((preset, format!("arm.joints[{i}].mit_preset")))
        });
        match own {
            Some((preset, key)) => self.ranges_of_preset(preset, &key),
            None => self.mit_ranges(),
        }
    }

    fn ranges_of_preset(&self, preset_name: &str, key: &str) -> Result<MitRanges, ConfigError> {
        let invalid = |key: &str, value: String, reason: String| ConfigError::Invalid {
            path: "configuration".into(),
            key: key.into(),
            value,
            reason,
        };
        let preset = MitRanges::preset(preset_name)
            .map_err(|e| invalid(key, preset_name.to_owned(), e.to_string()))?;
        match self.mit.torque_limit_nm {
            None => Ok(preset),
            Some(t_nm) => preset
                .with_torque_max(t_nm as f32)
                .map_err(|e| invalid("mit.torque_limit_nm", t_nm.to_string(), e.to_string())),
        }
    }

    /// The CAN id node `node_id`'s MIT replies come under: its arm joint's `reply_id`, else
    /// `[mit] reply_id`.
    pub fn mit_reply_id_of(&self, node_id: u8) -> ReplyId {
        self.arm
            .as_ref()
            .and_then(|arm| arm.joints.iter().find(|j| j.node == node_id)?.reply_id)
            .unwrap_or(self.mit.reply_id)
    }

    /// The MIT dialect of node `node_id`, which speaks `protocol` (`mit` or `damiao`), with
    /// its reply id.
    pub fn mit_dialect_of(
        &self,
        protocol: DriveProtocol,
        node_id: u8,
    ) -> Result<MitDialect, ConfigError> {
        match (protocol, self.mit_reply_id_of(node_id)) {
            (DriveProtocol::Damiao, ReplyId::Master(master_id)) => {
                Ok(MitDialect::Damiao { master_id })
            }
            (DriveProtocol::Damiao, ReplyId::Motor) => Err(ConfigError::Invalid {
                path: "configuration".into(),
                key: "mit.reply_id".into(),
                value: "motor".into(),
                reason:
                    "a Damiao motor replies under its master id (its MST_ID register): give that id"
                        .into(),
            }),
            (_, reply_id) => Ok(MitDialect::Standard { reply_id }),
        }
    }
}
